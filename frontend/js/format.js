// Pure formatting helpers: numbers, ages, progress fractions.

export const ACTIVE_STATES = ["queued", "running"];

export function isActive(state) {
  return ACTIVE_STATES.includes(state);
}

export function clamp01(x) {
  return Number.isFinite(x) ? Math.min(1, Math.max(0, x)) : 0;
}

/** A short number: 3 significant digits, no exponent for everyday sizes. */
export function fmt(x, digits = 3) {
  if (x === null || x === undefined || Number.isNaN(x)) return "–";
  if (!Number.isFinite(x)) return x > 0 ? "∞" : "−∞";
  if (x === 0) return "0";
  const a = Math.abs(x);
  if (a >= 1e5 || a < 1e-3) return x.toExponential(digits - 1);
  return String(Number(x.toPrecision(digits)));
}

/** A rendered video's status line: its γ, camera and size, and whether it was rendered or cached. */
export function videoSummary({ gamma, unit = "", camera, bytes = 0, cached = false, seconds = 0, place = null }) {
  // place: where the video is, said instead of the γ (a region's point: "γ = …, edge = …")
  const size = bytes >= 1e6 ? `${fmt(bytes / 1e6)} MB` : `${Math.max(1, Math.round(bytes / 1e3))} kB`;
  const how = cached ? "from the server's cache" : `rendered in ${Math.max(1, Math.round(seconds))} s`;
  return `${place ?? `γ = ${fmt(gamma)}${unit ? ` ${unit}` : ""}`} · ${camera} camera · ${size} · ${how}`;
}

export function fmtGamma(g, unit) {
  if (g === null || g === undefined) return "–";
  return unit ? `${fmt(g)} ${unit}` : fmt(g);
}

export function formatAge(seconds) {
  if (!Number.isFinite(seconds) || seconds < 0) return "–";
  if (seconds < 60) return `${Math.floor(seconds)} s`;
  if (seconds < 3600) return `${Math.floor(seconds / 60)} min`;
  if (seconds < 86400) return `${Math.floor(seconds / 3600)} h`;
  return `${Math.floor(seconds / 86400)} d`;
}

/** Seconds since an ISO time, by the clock `now` (ms). */
export function ageOf(iso, now = Date.now()) {
  const t = Date.parse(iso);
  return Number.isFinite(t) ? (now - t) / 1000 : NaN;
}

/** How far a job has come from gamma0 towards its target, in [0, 1] (either direction). */
export function gammaFraction(job) {
  if (job.gamma_reached === null || job.gamma_reached === undefined) return 0;
  const span = job.gamma_target - job.gamma0;
  if (span === 0) return 1;
  return clamp01((job.gamma_reached - job.gamma0) / span);
}

export function evalFraction(job) {
  return job.budget > 0 ? clamp01(job.evaluations / job.budget) : 0;
}

export function progressTexts(job) {
  const unit = job.gamma_unit;
  return {
    gamma: `γ ${fmtGamma(job.gamma_reached ?? job.gamma0, unit)} of ${fmt(job.gamma_target)}`,
    evals: `${job.evaluations} of ${job.budget} evals`,
  };
}

/** What a finished job's final report says about the task under the completion rules. */
export function completionFacts(final) {
  if (!final) return [];
  const out = [];
  const w = final.walks_on;
  if (w) out.push(w.done ? `final controller: task done, walks on ${w.walked_on} of ${w.of}` : `final controller fails: ${w.reason}`);
  const c = final.walks_on_compare;
  if (c) out.push(c.done ? `at γ compare: walks on ${c.walked_on} of ${c.of}` : `at γ compare: fails (${c.reason})`);
  const i = final.interpolation;
  if (i && i.samples) out.push(`interpolated: ${Math.round(100 * i.share)}% of ${i.samples} γ do the task`);
  return out;
}

/** The final report's per-kind robustness (`robustness_report`) as table rows: one per kind
 * of perturbation, "survived/runs" at the small and the large magnitude and both; null without one. */
export function robustnessRows(report) {
  if (!report || !report.by_kind) return null;
  const cell = (c) => (c && c.runs ? { text: `${c.survived}/${c.runs}`, share: c.survived / c.runs } : { text: "–", share: null });
  const rows = Object.entries(report.by_kind).map(([kind, m]) => ({
    kind, small: cell(m.small), large: cell(m.large), both: cell(m.both) }));
  const mag = report.by_magnitude || {};
  rows.push({ kind: "every kind", small: cell(mag.small), large: cell(mag.large),
    both: cell({ runs: report.runs, survived: report.survived }) });
  return rows;
}

/** The built-in courses a job's task can walk (GET /api/courses), as select options {value, label}. */
export function courseOptions(courses, task) {
  return (courses || []).filter((c) => c.task === task)
    .map((c) => ({ value: c.name, label: `${c.name} · ${c.footfalls} footfalls: ${c.title}` }));
}

/** A course run's verdict line: {text, ok}. */
export function courseVerdict(result, course = null) {
  if (!result) return { text: "", ok: null };
  const of = course?.footfalls ?? result.course?.footfalls;
  if (result.done) return { text: `Course done: ${result.footfalls} of ${of ?? result.footfalls} footfalls`, ok: true };
  return { text: `Not done: ${result.reason || result.status || "the course was not finished"}`, ok: false };
}

/** A course run's obstacles as table rows: [{n, gamma, footfalls, verdict, ok}] (γ with its unit,
 * "plain ground" for a stretch without one; "passed" or why not). */
export function courseObstacleRows(result, unit = "") {
  return (result?.obstacles || []).map((o, i) => ({
    n: String(i + 1),
    gamma: o.gamma === null || o.gamma === undefined ? "plain ground" : fmtGamma(o.gamma, unit),
    footfalls: o.footfalls === undefined ? "–" : String(o.footfalls),
    verdict: o.passed ? "passed" : o.reason || (o.reached ? "not passed" : "not reached"),
    ok: Boolean(o.passed),
  }));
}

/** A job's robust evaluation (`options.robust`) in one line, e.g. "robust: K 8, mixed, fails past
 * 0 % failed, penalty 1" (a candidate fails when more than that share of its K scenarios fail);
 * null when the job runs without it. */
export function robustSummary(options) {
  const r = options?.robust;
  if (!r || typeof r !== "object") return null;
  const parts = [`K ${r.scenarios ?? "–"}`];
  if (r.magnitude) parts.push(r.magnitude);
  if (Number.isFinite(r.max_fail_share)) parts.push(`fails past ${fmt(100 * r.max_fail_share)} % failed`);
  if (Number.isFinite(r.fail_penalty)) parts.push(`penalty ${fmt(r.fail_penalty)}`);
  if (Array.isArray(r.kinds) && r.kinds.length) parts.push(`kinds ${r.kinds.join(" + ")}`);
  return `robust: ${parts.join(", ")}`;
}
