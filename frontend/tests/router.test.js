import { test } from "node:test";
import assert from "node:assert/strict";
import { parseRoute, runsHref } from "../js/router.js";

test("hash routes", () => {
  assert.deepEqual(parseRoute(""), { page: "runs", params: {} });
  assert.deepEqual(parseRoute("#/?state=running&task=HILL"), { page: "runs", params: { state: "running", task: "HILL" } });
  assert.deepEqual(parseRoute("#/new"), { page: "new", params: {} });
  assert.deepEqual(parseRoute("#/new-region?task=HILL"), { page: "newRegion", params: { task: "HILL" } });
  assert.deepEqual(parseRoute("#/jobs/12"), { page: "job", id: 12, params: {} });
  assert.deepEqual(parseRoute("#/experiments/3"), { page: "experiment", id: 3, params: {} });
  assert.equal(parseRoute("#/jobs/abc").page, "notfound");
  assert.equal(runsHref({ state: "failed", task: "" }), "#/?state=failed");
  assert.equal(runsHref({}), "#/");
});
