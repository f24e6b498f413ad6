import { test } from "node:test";
import assert from "node:assert/strict";
import { buildRegion, buildRobust, buildRun, checkRegion, checkRun, fieldErrors, fieldOf, hasErrors, optionDefaults, parseNumber,
  regionDefaults, regionTasks, robustDefaults, robustRules, ruleProblem, schemaDefaults } from "../js/forms.js";

const HILL = { name: "HILL", delta_gamma: 3, gamma_target: 30, compare_gamma: 18, c0: 0.01 };

test("advanced options are prefilled from the task and the schema's defaults", () => {
  const openapi = { components: { schemas: { RunOptions: { properties: {
    window_scale: { default: 1 }, batch_size: { default: 16 }, robustness_runs: { default: 8 } } } } } };
  const d = optionDefaults(HILL, schemaDefaults(openapi));
  assert.deepEqual(d, { delta_gamma: "3", gamma_target: "30", compare_gamma: "18", c0: "0.01", window_scale: "1",
    batch_size: "16", robustness_runs: "8", robustness_report_runs: "0" });
  assert.equal(optionDefaults(HILL).robustness_runs, "16");  // fallbacks without the schema
});

test("one method makes a job, several an experiment", () => {
  const values = { task: "HILL", budget: "60", seed: "1", options: { c0: "0.01", gamma_target: "" } };
  const one = buildRun({ ...values, methods: ["STOC2"] });
  assert.equal(one.url, "/api/jobs");
  assert.deepEqual(one.body, { task: "HILL", budget: 60, seed: 1, options: { c0: 0.01 }, method: "STOC2" });
  const many = buildRun({ ...values, methods: ["STOC2", "HYBRID"] });
  assert.equal(many.kind, "experiment");
  assert.deepEqual(many.body.methods, ["STOC2", "HYBRID"]);
  assert.equal(buildRun({ ...values, methods: [] }).kind, "experiment");  // the API says a method is needed
});

test("text that is not a number is sent as is, for the API to name the problem", () => {
  assert.equal(parseNumber(" 12.5 "), 12.5);
  assert.equal(parseNumber(""), null);
  assert.equal(parseNumber("abc"), "abc");
  assert.equal(buildRun({ task: "HILL", methods: ["GRAD"], budget: "lots", seed: "", options: {} }).body.budget, "lots");
});

test("a 422's loc names the field", () => {
  assert.equal(fieldOf(["body", "budget"]), "budget");
  assert.equal(fieldOf(["body", "options", "delta_gamma"]), "options.delta_gamma");
  assert.equal(fieldOf(["body", "methods", 1]), "methods");
  assert.equal(fieldOf(["body", "method"]), "methods");
  assert.equal(fieldOf(["body"]), null);
  assert.equal(fieldOf(null), null);
});

test("validation details map to fields; the rest is general", () => {
  const detail = [{ loc: ["body", "budget"], msg: "Input should be greater than or equal to 1" },
    { loc: ["body", "options", "c0"], msg: "too big" }, { loc: ["body", "character"], msg: "unknown" }];
  const e = fieldErrors(detail, ["budget", "options.c0"]);
  assert.deepEqual(e.fields, { budget: ["Input should be greater than or equal to 1"], "options.c0": ["too big"] });
  assert.deepEqual(e.other, ["body.character: unknown"]);
  assert.deepEqual(fieldErrors("request body too big").other, ["request body too big"]);
});

// RobustOptions as the server's OpenAPI document has it (pydantic's bounds)
const OPENAPI = { components: { schemas: { RobustOptions: { properties: {
  scenarios: { type: "integer", minimum: 1, maximum: 32, default: 4 },
  max_fail_share: { type: "number", minimum: 0, exclusiveMaximum: 1, default: 0.25 },
  fail_penalty: { type: "number", minimum: 0, maximum: 1e6, default: 1 },
  magnitude: { type: "string", enum: ["small", "large", "mixed"], default: "small" },
  kinds: { anyOf: [{ type: "array" }, { type: "null" }] } } } } } };
const ROBUST_ON = { on: true, scenarios: "2", magnitude: "large", max_fail_share: "0.25", fail_penalty: "2" };

test("robust evaluation is off by default; on, it starts at K 8, mixed, no failure tolerated, penalty 1", () => {
  assert.deepEqual(robustDefaults(), { on: false, scenarios: "8", magnitude: "mixed", max_fail_share: "0", fail_penalty: "1" });
  assert.equal(buildRobust(robustDefaults()), null);
  assert.deepEqual(buildRobust({ ...robustDefaults(), on: true }),
    { scenarios: 8, magnitude: "mixed", max_fail_share: 0, fail_penalty: 1 });
  const off = buildRun({ task: "HILL", methods: ["STOC2"], budget: "3", seed: "0", options: {}, robust: robustDefaults() });
  assert.equal("robust" in off.body.options, false);
  assert.equal("robust" in buildRun({ task: "HILL", methods: ["STOC2"], options: {} }).body.options, false);
});

test("robust on goes into options.robust of a job and of an experiment", () => {
  const values = { task: "HILL", budget: "3", seed: "0", options: { batch_size: "4" }, robust: ROBUST_ON };
  const want = { scenarios: 2, magnitude: "large", max_fail_share: 0.25, fail_penalty: 2 };
  const job = buildRun({ ...values, methods: ["STOC2"] });
  assert.deepEqual(job.body, { task: "HILL", budget: 3, seed: 0, method: "STOC2", options: { batch_size: 4, robust: want } });
  const exp = buildRun({ ...values, methods: ["STOC2", "HYBRID"] });
  assert.equal(exp.url, "/api/experiments");
  assert.deepEqual(exp.body.options.robust, want);
  // an emptied number is left to the server's default; text that is no number is sent as is
  assert.deepEqual(buildRobust({ ...ROBUST_ON, fail_penalty: " ", scenarios: "many" }),
    { scenarios: "many", magnitude: "large", max_fail_share: 0.25 });
});

test("the robust fields' rules come from the server's schema", () => {
  const rules = robustRules(OPENAPI);
  assert.deepEqual(rules.scenarios, { type: "integer", minimum: 1, maximum: 32, choices: null, checked: true });
  assert.deepEqual(rules.magnitude.choices, ["small", "large", "mixed"]);
  assert.equal(ruleProblem(8, rules.scenarios), null);
  assert.equal(ruleProblem(0, rules.scenarios), "Input should be greater than or equal to 1");
  assert.equal(ruleProblem(33, rules.scenarios), "Input should be less than or equal to 32");
  assert.equal(ruleProblem(2.5, rules.scenarios), "Input should be a valid integer");
  assert.equal(ruleProblem("many", rules.scenarios), "Input should be a valid integer");
  assert.equal(ruleProblem(0.99, rules.max_fail_share), null);
  assert.equal(ruleProblem(1, rules.max_fail_share), "Input should be less than 1");
  assert.equal(ruleProblem(-0.1, rules.max_fail_share), "Input should be greater than or equal to 0");
  assert.equal(ruleProblem("x", rules.fail_penalty), "Input should be a valid number");
  assert.equal(ruleProblem("huge", rules.magnitude), "Input should be 'small', 'large' or 'mixed'");
  // a narrower schema is followed, not a copy of today's bounds
  const narrower = robustRules({ components: { schemas: { RobustOptions: { properties: {
    scenarios: { type: "integer", minimum: 1, maximum: 16 } } } } } });
  assert.equal(ruleProblem(20, narrower.scenarios), "Input should be less than or equal to 16");
  // without the schema: no client-side checks (the server answers), the form's own magnitudes
  const none = robustRules(null);
  assert.equal(ruleProblem(1000, none.scenarios), null);
  assert.deepEqual(none.magnitude.choices, ["small", "large", "mixed"]);
});

test("client-side checks of the robust group, by field, before anything is sent", () => {
  const rules = robustRules(OPENAPI);
  const body = (robust) => buildRun({ task: "HILL", methods: ["STOC2"], options: {}, robust }).body;
  assert.equal(hasErrors(checkRun(body(ROBUST_ON), rules)), false);
  assert.equal(hasErrors(checkRun(body({ ...ROBUST_ON, scenarios: "40" }), robustRules(null))), false);
  assert.equal(hasErrors(checkRun(body({ ...ROBUST_ON, on: false, scenarios: "40" }), rules)), false);  // off: not sent
  const e = checkRun(body({ ...ROBUST_ON, scenarios: "40", max_fail_share: "1", fail_penalty: "-1" }), rules);
  assert.deepEqual(e, { other: [], fields: {
    "options.robust.scenarios": ["Input should be less than or equal to 32"],
    "options.robust.max_fail_share": ["Input should be less than 1"],
    "options.robust.fail_penalty": ["Input should be greater than or equal to 0"] } });
});

test("the server's 422s for the robust fields land on those fields", () => {
  assert.equal(fieldOf(["body", "options", "robust", "scenarios"]), "options.robust.scenarios");
  assert.equal(fieldOf(["body", "options", "robust", "kinds", 0]), "options.robust.kinds");
  assert.equal(fieldOf(["body", "options", "robust"]), "options.robust");
  const known = ["options.robust", "options.robust.scenarios", "options.robust.max_fail_share"];
  const e = fieldErrors([
    { loc: ["body", "options", "robust", "scenarios"], msg: "Input should be less than or equal to 32" },
    { loc: ["body", "options", "robust", "max_fail_share"], msg: "Input should be less than 1" },
    { loc: ["body", "options", "robust"], msg: "Input should be a valid dictionary or instance of RobustOptions" },
    { loc: ["body", "options", "robust", "kinds"], msg: "must not list a kind twice" }], known);
  assert.deepEqual(e.fields, { "options.robust.scenarios": ["Input should be less than or equal to 32"],
    "options.robust.max_fail_share": ["Input should be less than 1"],
    "options.robust": ["Input should be a valid dictionary or instance of RobustOptions"] });
  assert.deepEqual(e.other, ["body.options.robust.kinds: must not list a kind twice"]);
});

const STEPUP = { name: "STEPUP", gamma0: 0, delta_gamma: 0.01, gamma_target: 0.65,
  axes: [{ name: "edge", value0: 0, delta: 0.02, lower: -0.15, upper: 0.15 }] };
const FRICTION = { name: "friction", value0: 0.75, delta: 0.05, lower: 0.05, upper: 0.8 };

test("a region's inputs follow its task and axis, inside the axis's bounds", () => {
  assert.deepEqual(regionTasks([STEPUP, { name: "ICE", axes: [] }, { name: "X" }]).map((t) => t.name), ["STEPUP"]);
  const d = regionDefaults(STEPUP, STEPUP.axes[0]);
  assert.deepEqual([d.low, d.high, d.gamma_target, d.rib_spacing, d.strategy, d.refine], ["-0.1", "0.1", "0.65", "0.05", "ribs", "0"]);
  const hill = regionDefaults({ name: "HILL", delta_gamma: 3, gamma_target: 30 }, FRICTION);
  assert.deepEqual([hill.low, hill.high, hill.rib_spacing], ["0.5", "0.8", "15"]);  // capped at the axis's upper bound
});

test("a region's request body: numbers parsed, empty ones left to the server, bad text sent as is", () => {
  const values = { ...regionDefaults(STEPUP, STEPUP.axes[0]), task: "STEPUP", character: "planar", rib_budget: "",
    high: "far" };
  const { url, body } = buildRegion(values);
  assert.equal(url, "/api/regions");
  assert.deepEqual(body, { task: "STEPUP", character: "planar", axis: "edge", axis_range: [-0.1, "far"],
    strategy: "ribs", method: "STOC2", gamma_target: 0.65, rib_spacing: 0.05, spine_budget: 2000, refine: 0,
    gamma_margin: 0, seed: 0 });
  assert.equal("refine" in buildRegion({ ...values, strategy: "lines" }).body, false);
  assert.equal("extend_ribs" in body, false);  // the checkbox off: the server's default
  assert.equal(buildRegion({ ...values, refine: "2", extend_ribs: true }).body.extend_ribs, true);
  assert.equal(fieldOf(["body", "axis_range", 1]), "axis_range");
});

test("a region's robust options go into its body's robust, checked and answered at robust.<field>", () => {
  const values = { ...regionDefaults(STEPUP, STEPUP.axes[0]), task: "STEPUP" };
  assert.equal("robust" in buildRegion({ ...values, robust: robustDefaults() }).body, false);  // off: not sent
  const { body } = buildRegion({ ...values, robust: { ...ROBUST_ON, scenarios: "40" } });
  assert.deepEqual(body.robust, { scenarios: 40, magnitude: "large", max_fail_share: 0.25, fail_penalty: 2 });
  assert.deepEqual(checkRegion(body, robustRules(OPENAPI)).fields, { "robust.scenarios": ["Input should be less than or equal to 32"] });
  assert.equal(hasErrors(checkRegion(buildRegion(values).body, robustRules(OPENAPI))), false);
  assert.equal(fieldOf(["body", "robust", "max_fail_share"]), "robust.max_fail_share");
  assert.equal(fieldOf(["body", "robust"]), "robust");
});
