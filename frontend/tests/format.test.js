import { test } from "node:test";
import assert from "node:assert/strict";
import { ageOf, evalFraction, fmt, formatAge, gammaFraction, progressTexts, robustSummary, videoSummary } from "../js/format.js";

test("gamma progress runs from gamma0 to the target, in either direction", () => {
  assert.equal(gammaFraction({ gamma0: 0, gamma_target: 30, gamma_reached: 15 }), 0.5);
  assert.equal(gammaFraction({ gamma0: 0, gamma_target: 30, gamma_reached: null }), 0);
  assert.equal(gammaFraction({ gamma0: 0, gamma_target: 30, gamma_reached: 45 }), 1);
  // ICE: friction falls from 0.18 to 0.08
  assert.ok(Math.abs(gammaFraction({ gamma0: 0.18, gamma_target: 0.08, gamma_reached: 0.13 }) - 0.5) < 1e-9);
});

test("evaluation progress against the budget", () => {
  assert.equal(evalFraction({ evaluations: 50, budget: 200 }), 0.25);
  assert.equal(evalFraction({ evaluations: 250, budget: 200 }), 1);
  assert.equal(evalFraction({ evaluations: 3, budget: 0 }), 0);
});

test("texts, numbers and ages", () => {
  const t = progressTexts({ gamma0: 0, gamma_target: 30, gamma_reached: 12.345, gamma_unit: "deg", evaluations: 7, budget: 60 });
  assert.deepEqual(t, { gamma: "γ 12.3 deg of 30", evals: "7 of 60 evals" });
  assert.equal(fmt(0.000012), "1.20e-5");
  assert.equal(fmt(null), "–");
  assert.equal(fmt(1234.5), "1230");
  assert.equal(formatAge(5.7), "5 s");
  assert.equal(formatAge(125), "2 min");
  assert.equal(formatAge(7300), "2 h");
  assert.equal(formatAge(200000), "2 d");
  assert.equal(ageOf("2026-01-01T00:00:10Z", Date.parse("2026-01-01T00:01:10Z")), 60);
});

test("a final report's completion facts: task done, walks on, interpolation", async () => {
  const { completionFacts } = await import("../js/format.js");
  assert.deepEqual(completionFacts(null), []);
  assert.deepEqual(completionFacts({
    walks_on: { done: true, walked_on: 20, of: 20 },
    walks_on_compare: { done: false, reason: "fell" },
    interpolation: { share: 0.95, samples: 40 },
  }), ["final controller: task done, walks on 20 of 20", "at γ compare: fails (fell)",
    "interpolated: 95% of 40 γ do the task"]);
  assert.deepEqual(completionFacts({ walks_on: { done: false, reason: "did not climb" } }),
    ["final controller fails: did not climb"]);
});

test("a video's status line: gamma, camera, size, rendered or cached", () => {
  assert.equal(videoSummary({ gamma: 4.5, unit: "deg", camera: "side", bytes: 1_530_000, seconds: 23.4 }),
    "γ = 4.5 deg · side camera · 1.53 MB · rendered in 23 s");
  assert.equal(videoSummary({ gamma: 0.1234, camera: "track", bytes: 52_000, cached: true }),
    "γ = 0.123 · track camera · 52 kB · from the server's cache");
  assert.equal(videoSummary({ gamma: 1, camera: "front", bytes: 10, seconds: 0.2 }),
    "γ = 1 · front camera · 1 kB · rendered in 1 s");
});

test("the final report's robustness per kind becomes one row per kind and a total", async () => {
  const { robustnessRows } = await import("../js/format.js");
  assert.equal(robustnessRows(undefined), null);
  assert.equal(robustnessRows({ share: 1 }), null);  // the old 16-run robustness has no kinds
  const report = { runs: 16, survived: 11, by_magnitude: { small: { runs: 8, survived: 7 }, large: { runs: 8, survived: 4 } },
    by_kind: { push: { small: { runs: 4, survived: 4 }, large: { runs: 4, survived: 1 }, both: { runs: 8, survived: 5 } },
      mass: { small: { runs: 4, survived: 3 }, large: { runs: 4, survived: 3 }, both: { runs: 8, survived: 6 } } } };
  const rows = robustnessRows(report);
  assert.deepEqual(rows.map((r) => r.kind), ["push", "mass", "every kind"]);
  assert.deepEqual(rows[0].large, { text: "1/4", share: 0.25 });
  assert.deepEqual(rows[2].both, { text: "11/16", share: 11 / 16 });
  assert.deepEqual(rows[2].small, { text: "7/8", share: 7 / 8 });
});

test("a course run's verdict, obstacles and the task's courses", async () => {
  const { courseObstacleRows, courseOptions, courseVerdict } = await import("../js/format.js");
  const courses = [
    { name: "staircase", task: "STEPUP", footfalls: 43, title: "a staircase" },
    { name: "changing-slope", task: "HILL", footfalls: 44, title: "a hill whose slope changes" },
  ];
  assert.deepEqual(courseOptions(courses, "HILL"),
    [{ value: "changing-slope", label: "changing-slope · 44 footfalls: a hill whose slope changes" }]);
  assert.deepEqual(courseOptions(courses, "PUSH"), []);
  assert.deepEqual(courseOptions(null, "HILL"), []);
  assert.deepEqual(courseVerdict({ done: true, footfalls: 44 }, { footfalls: 44 }),
    { text: "Course done: 44 of 44 footfalls", ok: true });
  assert.deepEqual(courseVerdict({ done: false, reason: "fell after 31 of 43 footfalls", footfalls: 31 }),
    { text: "Not done: fell after 31 of 43 footfalls", ok: false });
  assert.deepEqual(courseVerdict(null), { text: "", ok: null });
  const rows = courseObstacleRows({ obstacles: [
    { gamma: 0.15, reached: true, passed: true, reason: null },
    { gamma: 0.6, reached: true, passed: false, reason: "did not get onto the step within two footfalls" },
    { gamma: null, reached: false, passed: false, reason: null, footfalls: 0 },
  ] }, "m");
  assert.deepEqual(rows, [
    { n: "1", gamma: "0.15 m", footfalls: "–", verdict: "passed", ok: true },
    { n: "2", gamma: "0.6 m", footfalls: "–", verdict: "did not get onto the step within two footfalls", ok: false },
    { n: "3", gamma: "plain ground", footfalls: "0", verdict: "not reached", ok: false },
  ]);
  assert.deepEqual(courseObstacleRows(null), []);
});

test("a robust job's options in one line; none without robust evaluation", () => {
  const robust = { scenarios: 8, max_fail_share: 0, fail_penalty: 1, magnitude: "mixed", kinds: null };
  assert.equal(robustSummary({ batch_size: 16, robust }), "robust: K 8, mixed, fails past 0 % failed, penalty 1");
  assert.equal(robustSummary({ robust: { ...robust, scenarios: 4, max_fail_share: 0.25, magnitude: "small",
    fail_penalty: 2.5, kinds: ["push", "mass"] } }), "robust: K 4, small, fails past 25 % failed, penalty 2.5, kinds push + mass");
  assert.equal(robustSummary({ robust: { ...robust, max_fail_share: 0.125 } }),
    "robust: K 8, mixed, fails past 12.5 % failed, penalty 1");
  assert.equal(robustSummary({ robust: null }), null);
  assert.equal(robustSummary({}), null);
  assert.equal(robustSummary(undefined), null);
});
