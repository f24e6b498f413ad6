import { test } from "node:test";
import assert from "node:assert/strict";
import { inspectionRows } from "../js/inspect.js";

const done = {
  done: true, reason: null, walked_on: 20, of: 20, max_penetration_m: 0.0079,
  checks: { footfalls_in_region: 14, region_covered_m: 2.045, speed_m_s: 0.549, nonfoot_impulse_ns: 0 },
  joints: [{ joint: "waist", peak_nm: 127, stop_nm: 0, limit_nm: 150 }, { joint: "l_hip", peak_nm: 219, stop_nm: 0, limit_nm: 250 }],
  contact_impulse_ns: {},
};

test("a controller that does the task: done, walks on, its worst joint by share of its limit", () => {
  const rows = inspectionRows(done);
  assert.deepEqual(rows[0], { label: "task done", value: "yes", ok: true });
  assert.deepEqual(rows[1], { label: "walks on past the scored window", value: "20 of 20 footfalls", ok: true });
  const worst = rows.find((r) => r.label.startsWith("worst joint"));
  assert.equal(worst.value, "l_hip 219 of 250 N·m (stop 0)");  // 0.88 of its limit beats the waist's 0.85
  assert.equal(rows.find((r) => r.label === "bodies touching the scene").value, "feet only");
  assert.equal(rows.find((r) => r.label.startsWith("deepest")).value, "7.9");
});

test("a controller that braces a thigh says so and has no walk-on row", () => {
  const rows = inspectionRows({ ...done, done: false, reason: "the r thigh pressed on the scene (16.3 N·s)",
    walked_on: 0, contact_impulse_ns: { r_thigh: 16.3 } });
  assert.deepEqual(rows[0], { label: "task done", value: "no: the r thigh pressed on the scene (16.3 N·s)", ok: false });
  assert.ok(!rows.some((r) => r.label.startsWith("walks on")));
  assert.equal(rows.find((r) => r.label === "bodies touching the scene").value, "r_thigh 16.3 N·s");
  assert.deepEqual(inspectionRows(null), []);
});

test("a 3D controller's planted feet: how far one turned per stance, absent for a planar one", () => {
  const rows = inspectionRows({ ...done, planted_foot_turn_deg: { median: 20.1, max: 158.3, stances: 33 } });
  assert.equal(rows.find((r) => r.label.startsWith("a planted foot")).value, "median 20.1, at most 158");
  assert.ok(!inspectionRows(done).some((r) => r.label.startsWith("a planted foot")));
});

test("a 3D controller's legs: how close they came, and a leg swung through the other is flagged", () => {
  const apart = inspectionRows({ ...done, legs_apart_m: { least: 0.032, overlapping_frames: 0, frames: 140 } });
  assert.deepEqual(apart.find((r) => r.label.startsWith("legs' least")), { label: "legs' least distance (mm)", value: "32", ok: true });
  const through = inspectionRows({ ...done, legs_apart_m: { least: -0.111, overlapping_frames: 12, frames: 140 } });
  const row = through.find((r) => r.label.startsWith("legs' least"));
  assert.equal(row.ok, false);
  assert.match(row.value, /^-111.* in 12 of 140 frames/);
  assert.ok(!inspectionRows(done).some((r) => r.label.startsWith("legs")));
});

test("where the legs collide, their push on each other is named beside the scene", () => {
  const rows = inspectionRows({ ...done, checks: { ...done.checks, legs_impulse_ns: 2.5 } });
  assert.equal(rows.find((r) => r.label.startsWith("the legs pushing")).value, "2.5");
  assert.ok(rows.some((r) => r.label === "bodies touching the scene or the other leg"));
});
