// Hash routes: #/ (runs, with filters), #/new, #/new-region, #/experiments/ID, #/jobs/ID.

export function parseRoute(hash) {
  const raw = (hash || "").replace(/^#/, "") || "/";
  const [path, query = ""] = raw.split("?");
  const params = Object.fromEntries(new URLSearchParams(query));
  const parts = path.split("/").filter(Boolean);
  if (parts.length === 0) return { page: "runs", params };
  if (parts[0] === "new" && parts.length === 1) return { page: "new", params };
  if (parts[0] === "new-region" && parts.length === 1) return { page: "newRegion", params };
  if (parts.length === 2 && /^\d+$/.test(parts[1])) {
    if (parts[0] === "jobs") return { page: "job", id: Number(parts[1]), params };
    if (parts[0] === "experiments") return { page: "experiment", id: Number(parts[1]), params };
  }
  return { page: "notfound", params, path };
}

export function runsHref(filters = {}) {
  const q = new URLSearchParams(Object.entries(filters).filter(([, v]) => v)).toString();
  return q ? `#/?${q}` : "#/";
}

export const jobHref = (id) => `#/jobs/${id}`;
export const experimentHref = (id) => `#/experiments/${id}`;
