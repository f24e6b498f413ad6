// Pure: the completion checks of one replayed controller (the motion's `inspect`
// report, stepstone.evaluation.inspect) as rows for the job page's check table.

import { fmt } from "./format.js";

const NAMES = {
  footfalls_in_region: "footfalls in the task's region",
  region_covered_m: "distance covered there (m)",
  speed_m_s: "mean speed over the scored steps (m/s)",
  obstacle_load_ns: "vertical impulse on the sill (N·s)",
  prop_travel_m: "box moved (m)",
  prop_other_share: "share of the push not by the hands",
  nonfoot_impulse_ns: "non-foot contact with the scene (N·s)",
};

/** Rows [{label, value, ok}] for an inspect report; ok is true, false or null (no verdict). */
export function inspectionRows(report) {
  if (!report) return [];
  const rows = [{
    label: "task done",
    value: report.done ? "yes" : `no: ${report.reason}`,
    ok: Boolean(report.done),
  }];
  if (report.done) {
    const then = (report.checks || {}).walk_on_stopped;
    rows.push({ label: "walks on past the scored window",
      value: `${report.walked_on} of ${report.of} footfalls${then ? ` (then: ${then})` : ""}`,
      ok: report.walked_on === report.of });
  }
  for (const [key, label] of Object.entries(NAMES)) {
    const v = (report.checks || {})[key];
    if (v !== undefined && v !== null) rows.push({ label, value: fmt(v), ok: null });
  }
  const joints = [...(report.joints || [])].sort((a, b) => b.peak_nm / b.limit_nm - a.peak_nm / a.limit_nm);
  if (joints.length) {
    const j = joints[0];
    rows.push({ label: "worst joint (motor + stop, of its limit)",
      value: `${j.joint} ${fmt(j.peak_nm)} of ${fmt(j.limit_nm)} N·m (stop ${fmt(j.stop_nm)})`,
      ok: j.peak_nm <= j.limit_nm });
  }
  const contacts = Object.entries(report.contact_impulse_ns || {}).sort((a, b) => b[1] - a[1]);
  const legsPush = (report.checks || {}).legs_impulse_ns;
  rows.push({ label: legsPush ? "bodies touching the scene or the other leg" : "bodies touching the scene",
    value: contacts.length ? contacts.map(([b, v]) => `${b} ${fmt(v)} N·s`).join(", ") : "feet only", ok: null });
  if (report.max_penetration_m !== undefined && report.max_penetration_m !== null) {
    rows.push({ label: "deepest penetration (mm)", value: fmt(1000 * report.max_penetration_m), ok: null });
  }
  const turn = report.planted_foot_turn_deg;
  if (turn) {
    rows.push({ label: "a planted foot's turn per stance (°)",
      value: `median ${fmt(turn.median)}, at most ${fmt(turn.max)}`, ok: null });
  }
  const legs = report.legs_apart_m;
  if (legs) {
    // negative: one leg inside the other (a model whose legs do not collide lets a leg swing through)
    rows.push({ label: "legs' least distance (mm)",
      value: fmt(1000 * legs.least) + (legs.overlapping_frames
        ? ` (one inside the other in ${legs.overlapping_frames} of ${legs.frames} frames)` : ""),
      ok: legs.overlapping_frames === 0 });
  }
  if (legsPush) rows.push({ label: "the legs pushing on each other (N·s)", value: fmt(legsPush), ok: null });
  return rows;
}
