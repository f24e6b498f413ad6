// Pure logic of the new-run form: defaults from the task, the request to send,
// the robust-evaluation group's checks (the server's bounds, read from its OpenAPI
// schema) and the API's 422 details mapped to the form's fields.

export const OPTION_FIELDS = [
  { key: "delta_gamma", label: "Δγ, continuation step", fromTask: "delta_gamma" },
  { key: "gamma_target", label: "γ target", fromTask: "gamma_target" },
  { key: "compare_gamma", label: "γ where quality is compared", fromTask: "compare_gamma" },
  { key: "c0", label: "c0, STOC's reward per unit γ", fromTask: "c0" },
  { key: "window_scale", label: "window scale", fallback: 1.0 },
  { key: "batch_size", label: "STOC batch size", fallback: 16, integer: true },
  { key: "robustness_runs", label: "robustness runs", fallback: 16, integer: true },
  { key: "robustness_report_runs", label: "per-kind robustness runs (0: none; at least 32)", fallback: 0,
    integer: true },
];

/** The run options' defaults from the OpenAPI document (fallbacks when it is absent). */
export function schemaDefaults(openapi) {
  const props = openapi?.components?.schemas?.RunOptions?.properties || {};
  const out = {};
  for (const f of OPTION_FIELDS) {
    if (f.fromTask) continue;
    out[f.key] = props[f.key] && props[f.key].default !== undefined ? props[f.key].default : f.fallback;
  }
  return out;
}

/** The advanced options prefilled for a task, as strings for the inputs. */
export function optionDefaults(task, defaults = schemaDefaults(null)) {
  const out = {};
  for (const f of OPTION_FIELDS) {
    const v = f.fromTask ? task?.[f.fromTask] : defaults[f.key];
    out[f.key] = v === null || v === undefined ? "" : String(v);
  }
  return out;
}

/** A number when the text is one, else the text itself (so the API names the problem). */
export function parseNumber(text) {
  const s = String(text ?? "").trim();
  if (s === "") return null;
  const n = Number(s);
  return Number.isFinite(n) ? n : s;
}

// Robust evaluation (`options.robust`, the server's RobustOptions): off unless the box is
// ticked; the form's own defaults (K 8, mixed magnitudes, no failed scenario tolerated,
// penalty 1) are sent explicitly, so the server's defaults never apply from the form.
export const ROBUST_FIELDS = [
  { key: "scenarios", label: "K, scenarios per candidate", initial: "8" },
  { key: "magnitude", label: "perturbation magnitude", initial: "mixed", choices: ["small", "large", "mixed"] },
  { key: "max_fail_share", label: "failure share tolerated (a candidate fails past it)", initial: "0" },
  { key: "fail_penalty", label: "penalty per unit failed share", initial: "1" },
];

/** The robust group's initial inputs: {on: false, scenarios: "8", …}. */
export function robustDefaults() {
  return { on: false, ...Object.fromEntries(ROBUST_FIELDS.map((f) => [f.key, f.initial])) };
}

/**
 * The rule of each robust field, from the OpenAPI document's RobustOptions schema (the server's
 * pydantic bounds: type, minimum, maximum, exclusiveMinimum, exclusiveMaximum, enum). Without the
 * document there are no client-side checks (the server still answers 422 with the field); the
 * magnitude select then offers the form's own list.
 */
export function robustRules(openapi) {
  const props = openapi?.components?.schemas?.RobustOptions?.properties;
  const out = {};
  for (const f of ROBUST_FIELDS) {
    const p = props?.[f.key];
    const rule = {};
    if (p) {
      for (const k of ["type", "minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum", "enum"]) {
        if (p[k] !== undefined) rule[k] = p[k];
      }
    }
    rule.choices = rule.enum || f.choices || null;
    rule.checked = Boolean(p);
    out[f.key] = rule;
  }
  return out;
}

const quoted = (xs) => xs.map((x) => `'${x}'`);

/** Why `value` breaks `rule` (pydantic's wording, so client and server read alike), or null. */
export function ruleProblem(value, rule) {
  if (!rule || !rule.checked) return null;
  if (rule.enum) {
    if (rule.enum.includes(value)) return null;
    const q = quoted(rule.enum);
    return `Input should be ${q.length > 1 ? `${q.slice(0, -1).join(", ")} or ${q.at(-1)}` : q[0]}`;
  }
  if (rule.type === "integer" || rule.type === "number") {
    if (typeof value !== "number") return `Input should be a valid ${rule.type === "integer" ? "integer" : "number"}`;
    if (rule.type === "integer" && !Number.isInteger(value)) return "Input should be a valid integer";
    if (rule.minimum !== undefined && value < rule.minimum) return `Input should be greater than or equal to ${rule.minimum}`;
    if (rule.exclusiveMinimum !== undefined && value <= rule.exclusiveMinimum) return `Input should be greater than ${rule.exclusiveMinimum}`;
    if (rule.maximum !== undefined && value > rule.maximum) return `Input should be less than or equal to ${rule.maximum}`;
    if (rule.exclusiveMaximum !== undefined && value >= rule.exclusiveMaximum) return `Input should be less than ${rule.exclusiveMaximum}`;
  }
  return null;
}

/** `options.robust` from the group's inputs ({on, scenarios, …} as text), or null when off;
 * an empty number is left out (the server's default), text that is no number sent as is. */
export function buildRobust(robust) {
  if (!robust?.on) return null;
  const out = {};
  for (const f of ROBUST_FIELDS) {
    const v = f.choices ? String(robust[f.key] ?? "").trim() || null : parseNumber(robust[f.key]);
    if (v !== null) out[f.key] = v;
  }
  return out;
}

/** Client-side problems of robust options against the server's rules (robustRules), in
 * fieldErrors' shape, at the fields `${prefix}.${key}`. */
function checkRobust(robust, rules, prefix) {
  const out = { fields: {}, other: [] };
  if (!robust) return out;
  for (const f of ROBUST_FIELDS) {
    if (!(f.key in robust)) continue;
    const why = ruleProblem(robust[f.key], rules[f.key]);
    if (why) out.fields[`${prefix}.${f.key}`] = [why];
  }
  return out;
}

/** Client-side problems of a run's request body: its robust fields; the rest is the server's. */
export const checkRun = (body, rules = robustRules(null)) => checkRobust(body?.options?.robust, rules, "options.robust");

/** Client-side problems of a region's request body: its robust fields; the rest is the server's. */
export const checkRegion = (body, rules = robustRules(null)) => checkRobust(body?.robust, rules, "robust");

export function hasErrors(errs) {
  return Object.keys(errs.fields).length > 0 || errs.other.length > 0;
}

/**
 * values = {task, character?, methods: [...], budget, seed, options: {key: text},
 * robust?: {on, scenarios, magnitude, max_fail_share, fail_penalty}}.
 * One method makes a job, several an experiment; both carry `options.robust` when it is on.
 */
export function buildRun(values) {
  const options = {};
  for (const f of OPTION_FIELDS) {
    const v = parseNumber(values.options?.[f.key]);
    if (v !== null) options[f.key] = v;
  }
  const robust = buildRobust(values.robust);
  if (robust) options.robust = robust;
  const base = { task: values.task, budget: parseNumber(values.budget), seed: parseNumber(values.seed), options };
  if (values.character) base.character = values.character;
  for (const k of ["budget", "seed"]) if (base[k] === null) delete base[k];
  const methods = values.methods || [];
  if (methods.length === 1) return { kind: "job", url: "/api/jobs", body: { ...base, method: methods[0] } };
  return { kind: "experiment", url: "/api/experiments", body: { ...base, methods } };
}

/** The form field a 422 `loc` names: "budget", "options.c0", "options.robust.scenarios",
 * "options.robust" (the group as a whole), a region's "robust.scenarios", "methods", or null. */
export function fieldOf(loc) {
  if (!Array.isArray(loc)) return null;
  const parts = loc[0] === "body" || loc[0] === "query" ? loc.slice(1) : loc;
  if (parts.length === 0) return null;
  if (parts[0] === "method" || parts[0] === "methods") return "methods";
  if (parts[0] === "options") {
    if (parts.length === 1) return "options";
    if (parts[1] === "robust" && parts.length > 2) return `options.robust.${parts[2]}`;
    return `options.${parts[1]}`;
  }
  if (parts[0] === "robust" && parts.length > 1) return `robust.${parts[1]}`;
  return String(parts[0]);
}

/** {fields: {field: [msg]}, other: [msg]} from a 422's detail (list or string). */
export function fieldErrors(detail, known = null) {
  const out = { fields: {}, other: [] };
  if (!Array.isArray(detail)) {
    if (detail) out.other.push(typeof detail === "string" ? detail : JSON.stringify(detail));
    return out;
  }
  for (const e of detail) {
    const field = fieldOf(e.loc);
    const msg = e.msg || "invalid";
    if (field && (!known || known.includes(field))) (out.fields[field] ||= []).push(msg);
    else out.other.push(e.loc ? `${e.loc.join(".")}: ${msg}` : msg);
  }
  return out;
}

// The new-region form (POST /api/regions, a RegionSpec): a box of a task's gamma and one of its
// further axes (the task's `axes`), covered by one method's 1-D paths.
export const REGION_NUMBERS = [
  { key: "gamma_target", label: "γ target (the box along γ)" },
  { key: "rib_spacing", label: "rib spacing (γ between ribs)" },
  { key: "spine_budget", label: "spine budget (evaluations; lines: each line's)" },
  { key: "rib_budget", label: "rib budget (evaluations of each rib)" },
  { key: "refine", label: "refinement rounds (ribs)" },
  { key: "gamma_margin", label: "γ margin (each controller also does the task this much farther along γ; 0: off)" },
  { key: "seed", label: "seed" },
];

/** The tasks a region can be asked of: those with a further axis. */
export const regionTasks = (tasks) => (tasks || []).filter((t) => (t.axes || []).length > 0);

/**
 * The form's inputs for a task and one of its axes, as strings: the task's target, ribs every 5 of
 * its steps, the axis's box 5 of its steps either side of value0 (inside its bounds), STOC2.
 */
export function regionDefaults(task, axis) {
  const round = (x) => String(Number(x.toPrecision(10)));
  const low = Math.max(axis.lower, axis.value0 - 5 * axis.delta);
  const high = Math.min(axis.upper, axis.value0 + 5 * axis.delta);
  return { axis: axis.name, low: round(low), high: round(high), strategy: "ribs", method: "STOC2",
    gamma_target: round(task.gamma_target), rib_spacing: round(5 * Math.abs(task.delta_gamma)),
    spine_budget: "2000", rib_budget: "300", refine: "0", gamma_margin: "0", seed: "0" };
}

/** The request body from the inputs (text); an empty number is left out (the server's default),
 * text that is no number sent as is so the API names the field; `values.extend_ribs` a checkbox's
 * boolean, sent only when on; `values.robust` as buildRun's. */
export function buildRegion(values) {
  const body = { task: values.task, axis: values.axis, axis_range: [parseNumber(values.low), parseNumber(values.high)],
    strategy: values.strategy, method: values.method };
  if (values.character) body.character = values.character;
  for (const f of REGION_NUMBERS) {
    const v = parseNumber(values[f.key]);
    if (v !== null) body[f.key] = v;
  }
  if (body.strategy === "lines" && body.refine === 0) delete body.refine;
  if (values.extend_ribs) body.extend_ribs = true;  // off: not sent (the server's default)
  const robust = buildRobust(values.robust);
  if (robust) body.robust = robust;
  return { url: "/api/regions", body };
}
