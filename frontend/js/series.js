// Pure bookkeeping of live runs: jobs by id and their path points by seq,
// updated from incremental point reads and from server-sent events.

export const SUMMARY_KEYS = ["state", "gamma_reached", "evaluations", "best_f", "stop_reason",
  "failure_reason", "points_count"];

export function lastSeq(points) {
  return points && points.length ? points[points.length - 1].seq : -1;
}

/** Points sorted by seq without duplicates; `existing` is not modified. */
export function mergePoints(existing, incoming) {
  if (!incoming || incoming.length === 0) return existing || [];
  const bySeq = new Map((existing || []).map((p) => [p.seq, p]));
  for (const p of incoming) bySeq.set(p.seq, p);
  return [...bySeq.values()].sort((a, b) => a.seq - b.seq);
}

/** A job with an event's summary applied (the summary carries a few live fields only). */
export function applySummary(job, summary) {
  if (!summary) return job;
  const out = { ...job };
  for (const k of SUMMARY_KEYS) if (k in summary) out[k] = summary[k];
  return out;
}

/** {jobs: {id: job}, points: {id: [points]}} from a list of jobs. */
export function initialRuns(jobs) {
  const runs = { jobs: {}, points: {} };
  for (const j of jobs) {
    runs.jobs[j.id] = j;
    runs.points[j.id] = [];
  }
  return runs;
}

/** Adds points read with ?after=N. */
export function addPoints(runs, jobId, points) {
  return { ...runs, points: { ...runs.points, [jobId]: mergePoints(runs.points[jobId] || [], points) } };
}

/**
 * Applies one server-sent event ("state", "point" or "progress").
 * Returns {runs, fetchAfter, stateChanged}: fetchAfter is the seq to read points
 * after when a point arrived out of order (a gap), else null.
 */
export function applyEvent(runs, type, data) {
  const summary = data && data.job;
  if (!summary || !(summary.id in runs.jobs)) return { runs, fetchAfter: null, stateChanged: false };
  const id = summary.id;
  const before = runs.jobs[id];
  let next = { ...runs, jobs: { ...runs.jobs, [id]: applySummary(before, summary) } };
  let fetchAfter = null;
  if (type === "point" && data.point) {
    const pts = runs.points[id] || [];
    const last = lastSeq(pts);
    if (data.point.seq === last + 1) next = addPoints(next, id, [data.point]);
    else if (data.point.seq > last + 1) fetchAfter = last;
  }
  return { runs: next, fetchAfter, stateChanged: before.state !== next.jobs[id].state };
}

/** The experiment's state from its jobs (as the API computes it). */
export function experimentState(jobs) {
  const states = new Set(jobs.map((j) => j.state));
  for (const s of ["running", "queued"]) if (states.has(s)) return s;
  if (states.has("failed")) return "failed";
  return states.size === 1 && states.has("cancelled") ? "cancelled" : "finished";
}

export function totalPoints(runs) {
  return Object.values(runs.points).reduce((n, pts) => n + pts.length, 0);
}
