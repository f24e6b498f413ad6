import { test } from "node:test";
import assert from "node:assert/strict";
import { addPoints, applyEvent, experimentState, initialRuns, lastSeq, mergePoints, totalPoints } from "../js/series.js";
import { job, point } from "./fixtures.js";

test("points merge by seq, sorted, without duplicates, leaving the input alone", () => {
  const a = [point(0, 0, 1), point(1, 3, 5)];
  const merged = mergePoints(a, [point(3, 9, 20), point(1, 3, 5), point(2, 6, 10)]);
  assert.deepEqual(merged.map((p) => p.seq), [0, 1, 2, 3]);
  assert.equal(a.length, 2);
  assert.equal(lastSeq(merged), 3);
  assert.equal(lastSeq([]), -1);
});

test("a point event in order is appended; an old one is ignored; a gap asks for a read", () => {
  let runs = addPoints(initialRuns([job(1, "STOC2")]), 1, [point(0, 0, 1)]);
  const ev = (p) => ({ job: { id: 1, state: "running", points_count: p.seq + 1, evaluations: p.evaluations }, point: p });
  let out = applyEvent(runs, "point", ev(point(1, 3, 5)));
  runs = out.runs;
  assert.equal(out.fetchAfter, null);
  assert.equal(totalPoints(runs), 2);
  assert.equal(runs.jobs[1].evaluations, 5);
  out = applyEvent(runs, "point", ev(point(1, 3, 5)));
  assert.equal(totalPoints(out.runs), 2);
  out = applyEvent(runs, "point", ev(point(4, 9, 30)));
  assert.equal(out.fetchAfter, 1);
  assert.equal(totalPoints(out.runs), 2);
});

test("state events update the job's summary and say when the state changed", () => {
  const runs = initialRuns([job(1, "GRAD", { state: "running" })]);
  const out = applyEvent(runs, "state", { job: { id: 1, state: "finished", stop_reason: "failed", extra: 1 } });
  assert.equal(out.stateChanged, true);
  assert.equal(out.runs.jobs[1].stop_reason, "failed");
  assert.equal(out.runs.jobs[1].extra, undefined);
  assert.equal(out.runs.jobs[1].budget, 100);
  assert.equal(applyEvent(runs, "progress", { job: { id: 1, state: "running" } }).stateChanged, false);
  // events of jobs not on the page are ignored
  assert.equal(applyEvent(runs, "state", { job: { id: 9, state: "running" } }).runs, runs);
});

test("an experiment's state follows its jobs, as the API computes it", () => {
  const s = (...states) => experimentState(states.map((st, i) => job(i, "GRAD", { state: st })));
  assert.equal(s("finished", "running", "queued"), "running");
  assert.equal(s("finished", "queued"), "queued");
  assert.equal(s("finished", "failed"), "failed");
  assert.equal(s("cancelled", "cancelled"), "cancelled");
  assert.equal(s("cancelled", "finished"), "finished");
});
