import { test } from "node:test";
import assert from "node:assert/strict";
import {
  compareFigure, compareGammaOf, compareRows, curveTrace, fallbackPoints, gammaFigure, gradEndPoints,
  mergeRegionPoints, methodColor, parameterFigure, plottedPoints, regionColourings, regionFigure,
} from "../js/figures.js";
import { job, point } from "./fixtures.js";

test("a curve plots gamma against cumulative evaluations, in the method's colour", () => {
  const t = curveTrace(job(1, "STOC2"), [point(0, 0, 1, "start"), point(1, 3, 17), point(2, 6, 33)]);
  assert.deepEqual(t.x, [1, 17, 33]);
  assert.deepEqual(t.y, [0, 3, 6]);
  assert.equal(t.name, "STOC2");
  assert.equal(t.line.color, methodColor("STOC2"));
  assert.equal(t.meta.role, "curve");
});

test("one curve per job, and plottedPoints counts only curve points", () => {
  const jobs = [job(1, "STOC2"), job(2, "HYBRID")];
  const pts = { 1: [point(0, 0, 1), point(1, 3, 5)], 2: [point(0, 0, 1), point(1, 3, 9, "stochastic fallback")] };
  const fig = gammaFigure({ jobs, points: pts, uirevision: "x" });
  assert.equal(fig.data.filter((t) => t.meta.role === "curve").length, 2);
  assert.equal(plottedPoints(fig), 4);
  assert.equal(fig.layout.uirevision, "x");
});

test("red circles where HYBRID falls back to stochastic search", () => {
  const jobs = [job(2, "HYBRID")];
  const pts = { 2: [point(0, 0, 1, "start"), point(1, 6, 40, "stochastic fallback"), point(2, 9, 60)] };
  assert.deepEqual(fallbackPoints(jobs, pts).map((m) => m.point.seq), [1]);
  const trace = gammaFigure({ jobs, points: pts }).data.find((t) => t.meta.role === "fallback");
  assert.deepEqual([trace.x, trace.y], [[40], [6]]);
  assert.equal(trace.marker.symbol, "circle-open");
  assert.match(trace.marker.color, /#d62728/);
});

test("a red × at GRAD's last point when it stopped failed, and at gradient failure points", () => {
  const failed = job(3, "GRAD", { state: "finished", stop_reason: "failed" });
  const pts = { 3: [point(0, 0, 1, "start"), point(1, 3, 30)] };
  assert.deepEqual(gradEndPoints([failed], pts).map((m) => m.point.seq), [1]);
  // a gradient-failure last point is marked once, not twice
  const pts2 = { 3: [point(0, 0, 1, "start"), point(1, 3, 30, "gradient failure")] };
  assert.equal(gradEndPoints([failed], pts2).length, 1);
  // still running, or stopped for the budget: no mark
  assert.equal(gradEndPoints([job(3, "GRAD")], pts).length, 0);
  assert.equal(gradEndPoints([{ ...failed, stop_reason: "budget spent" }], pts).length, 0);
  // only GRAD's own stop counts
  assert.equal(gradEndPoints([{ ...failed, method: "STOC2" }], pts).length, 0);
  const trace = gammaFigure({ jobs: [failed], points: pts }).data.find((t) => t.meta.role === "grad-end");
  assert.equal(trace.marker.symbol, "x");
});

test("no marker traces when nothing is marked", () => {
  const fig = gammaFigure({ jobs: [job(1, "STOC2")], points: { 1: [point(0, 0, 1)] } });
  assert.deepEqual(fig.data.map((t) => t.meta.role), ["curve"]);
});

test("a dashed line at the comparison gamma, the experiment's before the task's", () => {
  const fig = gammaFigure({ jobs: [], points: {}, compareGamma: 18, gammaUnit: "deg" });
  assert.equal(fig.layout.shapes.length, 1);
  assert.equal(fig.layout.shapes[0].y0, 18);
  assert.equal(fig.layout.shapes[0].line.dash, "dash");
  assert.match(fig.layout.yaxis.title.text, /deg/);
  assert.equal(gammaFigure({ jobs: [], points: {} }).layout.shapes.length, 0);
  assert.equal(compareGammaOf({ options: { compare_gamma: 12 }, compare_gamma: 12 }, { compare_gamma: 18 }), 12);
  assert.equal(compareGammaOf({ options: { compare_gamma: null }, compare_gamma: null }, { compare_gamma: 18 }), 18);
  assert.equal(compareGammaOf(null, null), null);
});

const done = (id, method, f, evaluations) => job(id, method, { state: "finished", evaluations,
  final: { f_compare: f, compare_gamma: 18 } });

test("final quality as ratios to HYBRID, with each method's evaluations", () => {
  const jobs = [done(1, "STOC2", 0.2, 100), done(2, "HYBRID", 0.1, 80), done(3, "GRAD", 0.05, 60)];
  const { rows, ratio } = compareRows(jobs, ["GRAD", "HYBRID", "STOC2"]);
  assert.equal(ratio, true);
  assert.deepEqual(rows.map((r) => r.method), ["GRAD", "HYBRID", "STOC2"]);
  assert.deepEqual(rows.map((r) => r.value), [0.5, 1, 2]);
  const fig = compareFigure({ jobs, methods: ["GRAD", "HYBRID", "STOC2"], compareGamma: 18 });
  assert.deepEqual(fig.data[0].x, [0.5, 1, 2]);
  assert.deepEqual(fig.data[0].text, ["0.5× · 60 evals", "1× · 80 evals", "2× · 100 evals"]);
  assert.match(fig.layout.title.text, /relative to HYBRID/);
});

test("methods without f_compare are listed with their status; without HYBRID's value, raw f", () => {
  const jobs = [done(1, "STOC2", 0.2, 100), job(2, "HYBRID", { evaluations: 30 }),
    job(3, "GRAD", { state: "finished", evaluations: 12, final: { f_compare: null } })];
  const { rows, ratio } = compareRows(jobs);
  assert.equal(ratio, false);
  assert.deepEqual(rows.map((r) => [r.value, r.status]), [[0.2, "done"], [null, "running"], [null, "not reached"]]);
  const fig = compareFigure({ jobs });
  assert.deepEqual(fig.data[0].text, ["f = 0.2 · 100 evals", "running · 30 evals", "not reached · 12 evals"]);
  assert.match(fig.layout.title.text, /no HYBRID value/);
});

test("a zero HYBRID f gives raw values rather than infinite ratios", () => {
  const { ratio } = compareRows([done(1, "HYBRID", 0, 10), done(2, "STOC2", 0.1, 10)]);
  assert.equal(ratio, false);
});

test("parameters against gamma, one trace per parameter with its unit", () => {
  const pts = [point(0, 0, 1), point(1, 10, 5)];
  const fig = parameterFigure({ points: pts, parameters: [{ name: "a", unit: "rad" }, { name: "b", unit: "s" }] });
  assert.deepEqual(fig.data.map((t) => t.name), ["a (rad)", "b (s)"]);
  assert.deepEqual(fig.data[1].x, [0, 10]);
  assert.deepEqual(fig.data[1].y, [-0, -10]);
  // without the task's parameter list, the names come from theta
  assert.deepEqual(parameterFigure({ points: pts }).data.map((t) => t.name), ["a", "b"]);
});

test("method colours come from the registry the API serves", async () => {
  const { registerMethods, methodColor: colour } = await import("../js/figures.js");
  assert.equal(colour("NEWMETHOD"), "#7f7f7f");
  registerMethods([{ name: "NEWMETHOD", colour: "#123456" }]);
  assert.equal(colour("NEWMETHOD"), "#123456");
});

// --- a region's map

const regionView = (points, check = null) => ({
  axes: [{ name: "height", unit: "m", from: 0, to: 0.5 }, { name: "edge", title: "step edge", unit: "m", from: -0.1, to: 0.1 }],
  points, check, subruns: [], strategy: "ribs",
});
const rp = (sub, i, gamma, value, f = 1, role = sub === 0 ? "spine" : "rib") => ({ sub, i, role, gamma, value, f, kind: "advance" });

test("region events merge by (sub-run, place): new points add, a refined point replaces its place", () => {
  const first = mergeRegionPoints([], [rp(0, 0, 0, 0), rp(0, 1, 0.02, 0)]);
  assert.deepEqual(first.map((p) => [p.sub, p.i]), [[0, 0], [0, 1]]);
  const next = mergeRegionPoints(first, [rp(0, 1, 0.02, 0, 0.5), rp(1, 0, 0.02, 0.02)]);
  assert.deepEqual(next.map((p) => [p.sub, p.i, p.f]), [[0, 0, 1], [0, 1, 0.5], [1, 0, 1]]);
  assert.equal(first.length, 2, "the input is not changed");
});

test("the region map: one line per sub-run, every controller coloured by f, the box, the check", () => {
  const pts = [rp(0, 0, 0, 0, 3), rp(0, 1, 0.03, 0, 2), rp(1, 0, 0.03, 0.02, 1), rp(1, 1, 0.03, 0.04, 0.5)];
  const fig = regionFigure({ view: regionView(pts) });
  assert.deepEqual(fig.data.filter((t) => t.meta.role === "region-line").map((t) => t.meta.sub), [0, 1]);
  const markers = fig.data.find((t) => t.meta.role === "region-points");
  assert.deepEqual(markers.x, [0, 0.03, 0.03, 0.03]);
  assert.deepEqual(markers.y, [0, 0, 0.02, 0.04]);
  assert.deepEqual(markers.marker.color, [3, 2, 1, 0.5]);
  assert.deepEqual(markers.customdata[2], [0.03, 0.02]);
  assert.equal(fig.layout.xaxis.title.text, "height (m)");
  assert.equal(fig.layout.yaxis.title.text, "edge (m)");
  assert.deepEqual([fig.layout.shapes[0].x1, fig.layout.shapes[0].y0], [0.5, -0.1]);
  assert.equal(fig.data.filter((t) => t.meta.role === "region-check").length, 0, "no check while it runs");
  const check = { cells: [{ gamma: 0.015, value: 0.01, done: true, reason: null },
    { gamma: 0.045, value: 0.03, done: false, reason: "not reached" }] };
  const done = regionFigure({ view: regionView(pts, check), picked: { gamma: 0.015, value: 0.01 } });
  const cells = done.data.filter((t) => t.meta.role === "region-check");
  assert.deepEqual(cells.map((t) => [t.meta.done, t.x.length]), [[true, 1], [false, 1]]);
  assert.match(cells[1].text[0], /not reached/);
  assert.deepEqual(done.data.find((t) => t.meta.role === "region-picked").x, [0.015]);
});

test("a robust region's map can colour its controllers by the share of scenarios each survived", () => {
  const pts = [{ ...rp(0, 0, 0, 0, 3), survived: null }, { ...rp(0, 1, 0.03, 0, 2), survived: 1 },
    { ...rp(1, 0, 0.03, 0.02, 1), survived: 0.75 }];
  const plain = regionView(pts);
  assert.deepEqual(regionColourings(plain), ["f"]);
  const byF = regionFigure({ view: plain, colour: "survived" }).data.find((t) => t.meta.role === "region-points");
  assert.deepEqual(byF.marker.color, [3, 2, 1], "not robust: f whatever is asked");
  const robust = { ...plain, robust: { scenarios: 4, fail_penalty: 1 } };
  assert.deepEqual(regionColourings(robust), ["f", "survived"]);
  const m = regionFigure({ view: robust, colour: "survived" }).data.find((t) => t.meta.role === "region-points");
  assert.deepEqual(m.marker.color, [null, 1, 0.75]);
  assert.deepEqual([m.marker.cmin, m.marker.cmax, m.marker.colorbar.title.text], [0, 1, "survived"]);
  assert.match(m.text[2], /survived 75 % of its scenarios/);
  assert.doesNotMatch(m.text[0], /survived/);
});
