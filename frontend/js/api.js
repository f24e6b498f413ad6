// The one API client. Every call returns parsed JSON or throws an ApiError:
// status 0 when the server cannot be reached, else the HTTP status with the
// API's `detail` (a list of {loc, msg} for 422s).

export class ApiError extends Error {
  constructor(status, message, detail = null) {
    super(message);
    this.name = "ApiError";
    this.status = status;
    this.detail = detail;
  }
}

const TOKEN_KEY = "stepstone.token";

function messageOf(status, detail) {
  if (Array.isArray(detail)) return detail.map((d) => d.msg).join("; ");
  if (typeof detail === "string") return detail;
  return `HTTP ${status}`;
}

function query(params) {
  const q = new URLSearchParams();
  for (const [k, v] of Object.entries(params || {})) if (v !== null && v !== undefined && v !== "") q.set(k, v);
  const s = q.toString();
  return s ? `?${s}` : "";
}

/** The file name a Content-Disposition header suggests (filename*=UTF-8'' or filename=), else `fallback`. */
export function filenameFrom(disposition, fallback = "") {
  if (!disposition) return fallback;
  const star = /filename\*\s*=\s*(?:UTF-8|utf-8)''([^;]+)/.exec(disposition);
  if (star) {
    try { return decodeURIComponent(star[1].trim()); } catch { /* a malformed escape: try the plain one */ }
  }
  const plain = /filename\s*=\s*(?:"([^"]*)"|([^;\s]+))/.exec(disposition);
  const name = plain ? (plain[1] ?? plain[2]) : "";
  return name.replace(/[\\/]/g, "_") || fallback;
}

export function createApi({ base = "", fetchImpl = (...a) => fetch(...a), storage = globalThis.localStorage,
  onReachable = () => {} } = {}) {
  // One request: the token when one is set; the Response when it is ok, else an ApiError
  async function send(method, path, body, accept = "application/json") {
    const headers = { Accept: accept };
    const token = storage?.getItem?.(TOKEN_KEY);
    if (token) headers.Authorization = `Bearer ${token}`;
    // every POST says JSON, even without a body: the API refuses anything else (415), which is
    // what keeps another site's form or no-cors fetch from cancelling or resuming a job
    if (body !== undefined || method !== "GET") headers["Content-Type"] = "application/json";
    let res;
    try {
      res = await fetchImpl(base + path, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
    } catch (err) {
      onReachable(false);
      throw new ApiError(0, `No answer from ${base || location.origin} (${err.message}).`);
    }
    onReachable(true);
    if (!res.ok) {
      const text = await res.text();
      let json = null;
      try { json = text ? JSON.parse(text) : null; } catch { json = null; }
      const detail = json?.detail ?? (text || null);
      const msg = res.status === 401 ? "This server needs an API token (set one with the key button)."
        : messageOf(res.status, detail);
      throw new ApiError(res.status, msg, detail);
    }
    return res;
  }
  async function request(method, path, body) {
    const res = await send(method, path, body);
    const text = await res.text();
    try { return text ? JSON.parse(text) : null; } catch { return null; }
  }
  /** A job's video at gamma (rendered by the server, which can take tens of seconds), fetched with
   * the token like every guarded request: {blob, filename, cached}. With `value`, a region job's
   * video of theta(gamma, value). */
  async function video(id, gamma, camera = "side", value = null) {
    const path = value === null ? `/api/jobs/${id}/video${query({ gamma, camera, download: 1 })}`
      : `/api/jobs/${id}/region/video${query({ gamma, value, camera, download: 1 })}`;
    const res = await send("GET", path, undefined, "video/mp4");
    const blob = await res.blob();
    return { blob, filename: filenameFrom(res.headers?.get?.("content-disposition"), `stepstone-job${id}-${camera}.mp4`),
      cached: res.headers?.get?.("x-stepstone-video") === "cached" };
  }
  const get = (path) => request("GET", path);
  const post = (path, body) => request("POST", path, body);

  return {
    request,
    health: () => get("/health"),
    openapi: () => get("/openapi.json"),
    tasks: (character = null) => get(`/api/tasks${query({ character })}`),
    characters: () => get("/api/characters"),
    methods: () => get("/api/methods"),
    jobs: (filters = {}) => get(`/api/jobs${query(filters)}`),
    job: (id) => get(`/api/jobs/${id}`),
    createJob: (body) => post("/api/jobs", body),
    cancel: (id) => post(`/api/jobs/${id}/cancel`),
    resume: (id, budget = null) => post(`/api/jobs/${id}/resume`, budget ? { budget } : undefined),
    points: (id, after = -1) => get(`/api/jobs/${id}/points${query({ after })}`),
    controller: (id, gamma) => get(`/api/jobs/${id}/controller${query({ gamma })}`),
    motion: (id, gamma) => get(`/api/jobs/${id}/motion${query({ gamma })}`),
    video,
    createRegion: (body) => post("/api/regions", body),
    region: (id) => get(`/api/jobs/${id}/region`),
    regionMotion: (id, gamma, value) => get(`/api/jobs/${id}/region/motion${query({ gamma, value })}`),
    regionUrl: (id) => `${base}/api/jobs/${id}/region/document`,
    courses: () => get("/api/courses"),
    /** Walk a course (a built-in one's name, or a course document) with the job's path. */
    walkCourse: (id, course) => post(`/api/jobs/${id}/course`, { course }),
    experiments: (filters = {}) => get(`/api/experiments${query(filters)}`),
    experiment: (id) => get(`/api/experiments/${id}`),
    createExperiment: (body) => post("/api/experiments", body),
    pathUrl: (id) => `${base}/api/jobs/${id}/path`,
    eventsUrl: (kind, id, after = 0) => `${base}/api/${kind}/${id}/events${query({ after: after || null })}`,
    token: () => storage?.getItem?.(TOKEN_KEY) || "",
    setToken: (t) => (t ? storage?.setItem?.(TOKEN_KEY, t) : storage?.removeItem?.(TOKEN_KEY)),
  };
}

/** All points of a job after seq `after`, read incrementally (pages of up to 10 000). */
export async function pointsAfter(api, id, after = -1) {
  const all = [];
  for (;;) {
    const page = await api.points(id, after);
    all.push(...page.data);
    if (page.count === 0 || page.count < 10000) return all;
    after = page.last_seq;
  }
}
