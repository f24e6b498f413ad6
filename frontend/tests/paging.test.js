import { test } from "node:test";
import assert from "node:assert/strict";
import { filtersOf, lastOffset, offsetOf, pageOf } from "../js/paging.js";

const items = (n) => Array.from({ length: n }, (_, i) => ({ id: i }));

test("a page knows its span, the count and its neighbours", () => {
  assert.deepEqual(pageOf({ data: items(50), count: 120, limit: 50, offset: 0 }),
    { from: 1, to: 50, count: 120, prev: null, next: 50, text: "1–50 of 120" });
  assert.deepEqual(pageOf({ data: items(50), count: 120, limit: 50, offset: 50 }),
    { from: 51, to: 100, count: 120, prev: 0, next: 100, text: "51–100 of 120" });
  assert.deepEqual(pageOf({ data: items(20), count: 120, limit: 50, offset: 100 }),
    { from: 101, to: 120, count: 120, prev: 50, next: null, text: "101–120 of 120" });
  assert.deepEqual(pageOf({ data: items(3), count: 3, limit: 50, offset: 0 }),
    { from: 1, to: 3, count: 3, prev: null, next: null, text: "1–3 of 3" });
  assert.equal(pageOf({ data: [], count: 0 }).text, "none");
});

test("a page past the end (the list shrank) leads back to the last page", () => {
  const p = pageOf({ data: [], count: 30, limit: 10, offset: 50 });
  assert.equal(p.text, "none on this page; 30 in all");
  assert.equal(p.prev, 20);
  assert.equal(p.next, null);
  assert.equal(lastOffset(30, 10), 20);
  assert.equal(lastOffset(31, 10), 30);
  assert.equal(lastOffset(0, 10), 0);
});

test("filters and the offset come from the hash's params, checked", () => {
  assert.deepEqual(filtersOf({ state: "running", character: "3d", sort: "x", offset: "50" }),
    { state: "running", task: "", method: "", character: "3d" });
  assert.deepEqual(filtersOf(), { state: "", task: "", method: "", character: "" });
  assert.equal(offsetOf({ offset: "100" }, 50), 100);
  assert.equal(offsetOf({ offset: "120" }, 50), 100);
  for (const bad of ["-50", "abc", "1e400", "", undefined]) assert.equal(offsetOf({ offset: bad }, 50), 0);
});
