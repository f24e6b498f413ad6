import { test } from "node:test";
import assert from "node:assert/strict";
import { buildRun, fieldErrors, fieldOf, optionDefaults, parseNumber, schemaDefaults } from "../js/forms.js";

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
