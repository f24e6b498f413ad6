import { test } from "node:test";
import assert from "node:assert/strict";
import { ApiError, createApi, filenameFrom, pointsAfter } from "../js/api.js";

const respond = (status, body) => async () => ({ ok: status < 400, status, text: async () => JSON.stringify(body) });

test("a 422 keeps the API's detail for the form", async () => {
  const detail = [{ loc: ["body", "budget"], msg: "Input should be greater than or equal to 1" }];
  const api = createApi({ fetchImpl: respond(422, { detail }), storage: null });
  const err = await api.createJob({}).catch((e) => e);
  assert.ok(err instanceof ApiError);
  assert.equal(err.status, 422);
  assert.deepEqual(err.detail, detail);
  assert.equal(err.message, "Input should be greater than or equal to 1");
});

test("an unreachable server is status 0 and is reported", async () => {
  const seen = [];
  const api = createApi({ base: "http://x", fetchImpl: async () => { throw new TypeError("fetch failed"); },
    storage: null, onReachable: (ok) => seen.push(ok) });
  await assert.rejects(api.tasks(), (err) => err.status === 0 && /No answer from http:\/\/x/.test(err.message));
  assert.deepEqual(seen, [false]);
});

test("requests carry the token and JSON bodies; queries skip empty filters", async () => {
  const calls = [];
  const store = new Map([["stepstone.token", "s3cret"]]);
  const storage = { getItem: (k) => store.get(k) ?? null };
  const api = createApi({ storage, fetchImpl: async (url, init) => { calls.push([url, init]); return respond(200, { data: [] })(); } });
  await api.jobs({ state: "running", task: "", method: null, limit: 50 });
  await api.createExperiment({ task: "HILL" });
  assert.equal(calls[0][0], "/api/jobs?state=running&limit=50");
  assert.equal(calls[1][1].headers.Authorization, "Bearer s3cret");
  assert.equal(calls[1][1].body, '{"task":"HILL"}');
  assert.equal(api.eventsUrl("experiments", 4), "/api/experiments/4/events");
  assert.equal(api.eventsUrl("jobs", 4, 17), "/api/jobs/4/events?after=17");
});

test("points are read incrementally after a seq", async () => {
  const urls = [];
  const api = createApi({ storage: null, fetchImpl: async (url) => {
    urls.push(url);
    return respond(200, { data: [{ seq: 3 }, { seq: 4 }], count: 2, last_seq: 4 })();
  } });
  const pts = await pointsAfter(api, 7, 2);
  assert.deepEqual(pts.map((p) => p.seq), [3, 4]);
  assert.deepEqual(urls, ["/api/jobs/7/points?after=2"]);
});

test("a POST without a body still says JSON (the API refuses other content types)", async () => {
  const calls = [];
  const api = createApi({ storage: null, fetchImpl: async (url, init) => { calls.push([url, init]); return respond(200, {})(); } });
  await api.cancel(3);
  await api.resume(3);
  await api.resume(3, 500);
  await api.job(3);
  assert.deepEqual(calls.map(([url, init]) => [url, init.method, init.headers["Content-Type"], init.body]), [
    ["/api/jobs/3/cancel", "POST", "application/json", undefined],
    ["/api/jobs/3/resume", "POST", "application/json", undefined],
    ["/api/jobs/3/resume", "POST", "application/json", '{"budget":500}'],
    ["/api/jobs/3", "GET", undefined, undefined],
  ]);
});

test("an error's detail list gives the message, whatever the status", async () => {
  const detail = [{ type: "busy", loc: [], msg: "200 event streams are open" }];
  const api = createApi({ fetchImpl: respond(503, { detail }), storage: null });
  const err = await api.job(1).catch((e) => e);
  assert.equal(err.status, 503);
  assert.equal(err.message, "200 event streams are open");
});

test("a video is fetched with the token, as a blob, with the server's file name", async () => {
  const calls = [];
  const store = new Map([["stepstone.token", "s3cret"]]);
  const headers = new Map([["content-disposition", 'attachment; filename="stepstone-job4-hill-g1.5-side.mp4"'],
    ["x-stepstone-video", "cached"]]);
  const blob = { size: 1234, type: "video/mp4" };
  const api = createApi({ storage: { getItem: (k) => store.get(k) ?? null }, fetchImpl: async (url, init) => {
    calls.push([url, init]);
    return { ok: true, status: 200, headers: { get: (k) => headers.get(k) ?? null }, blob: async () => blob };
  } });
  const got = await api.video(4, 1.5, "side");
  assert.equal(calls[0][0], "/api/jobs/4/video?gamma=1.5&camera=side&download=1");
  assert.equal(calls[0][1].headers.Authorization, "Bearer s3cret");
  assert.equal(calls[0][1].headers.Accept, "video/mp4");
  assert.deepEqual(got, { blob, filename: "stepstone-job4-hill-g1.5-side.mp4", cached: true });
});

test("a refused video is an ApiError with the API's message", async () => {
  const detail = [{ type: "render_unavailable", loc: [], msg: "MuJoCo cannot render here" }];
  const api = createApi({ fetchImpl: respond(501, { detail }), storage: null });
  const err = await api.video(1, 0.5).catch((e) => e);
  assert.ok(err instanceof ApiError);
  assert.equal(err.status, 501);
  assert.equal(err.message, "MuJoCo cannot render here");
});

test("file names from Content-Disposition", () => {
  assert.equal(filenameFrom('attachment; filename="a b.mp4"'), "a b.mp4");
  assert.equal(filenameFrom("attachment; filename=plain.mp4; size=3"), "plain.mp4");
  assert.equal(filenameFrom("attachment; filename*=utf-8''%CE%B3.mp4"), "γ.mp4");
  assert.equal(filenameFrom('attachment; filename="../../etc.mp4"'), ".._.._etc.mp4");
  assert.equal(filenameFrom(null, "fallback.mp4"), "fallback.mp4");
  assert.equal(filenameFrom("inline", "fallback.mp4"), "fallback.mp4");
});

test("courses: the list, and a walk POSTs the course by name or as a document", async () => {
  const calls = [];
  const api = createApi({ storage: null, fetchImpl: async (url, init) => { calls.push([url, init]); return respond(200, {})(); } });
  await api.courses();
  await api.walkCourse(5, "changing-slope");
  await api.walkCourse(5, { task: "HILL", segments: [] });
  assert.deepEqual(calls.map(([url, init]) => [url, init.method, init.body]), [
    ["/api/courses", "GET", undefined],
    ["/api/jobs/5/course", "POST", '{"course":"changing-slope"}'],
    ["/api/jobs/5/course", "POST", '{"course":{"task":"HILL","segments":[]}}'],
  ]);
});
