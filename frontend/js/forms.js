// Pure logic of the new-run form: defaults from the task, the request to send,
// and the API's 422 details mapped to the form's fields.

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

/**
 * values = {task, character?, methods: [...], budget, seed, options: {key: text}}.
 * One method makes a job, several an experiment.
 */
export function buildRun(values) {
  const options = {};
  for (const f of OPTION_FIELDS) {
    const v = parseNumber(values.options?.[f.key]);
    if (v !== null) options[f.key] = v;
  }
  const base = { task: values.task, budget: parseNumber(values.budget), seed: parseNumber(values.seed), options };
  if (values.character) base.character = values.character;
  for (const k of ["budget", "seed"]) if (base[k] === null) delete base[k];
  const methods = values.methods || [];
  if (methods.length === 1) return { kind: "job", url: "/api/jobs", body: { ...base, method: methods[0] } };
  return { kind: "experiment", url: "/api/experiments", body: { ...base, methods } };
}

/** The form field a 422 `loc` names: "budget", "options.c0", "methods", or null. */
export function fieldOf(loc) {
  if (!Array.isArray(loc)) return null;
  const parts = loc[0] === "body" || loc[0] === "query" ? loc.slice(1) : loc;
  if (parts.length === 0) return null;
  if (parts[0] === "method" || parts[0] === "methods") return "methods";
  if (parts[0] === "options") return parts.length > 1 ? `options.${parts[1]}` : "options";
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
