// Pure builders of the Plotly figures ({data, layout}); no DOM here.
// The experiment figure is the paper's Figures 3-6: gamma against cumulative
// evaluations per method, and each method's final quality relative to HYBRID's.

import { fmt } from "./format.js";

// Each method's colour, from the method registry (GET /api/methods, see registerMethods).
export const METHOD_COLORS = {};
const MARK_RED = "#d62728";
const FONT = { family: "system-ui, -apple-system, Segoe UI, sans-serif", size: 12 };

export function methodColor(method) {
  return METHOD_COLORS[method] || "#7f7f7f";
}

/** Take the methods' colours from the catalogue ([{name, colour}], the API's order). */
export function registerMethods(methods) {
  for (const m of methods || []) if (m.colour) METHOD_COLORS[m.name] = m.colour;
}

function baseLayout(uirevision, extra = {}) {
  return {
    uirevision, font: FONT, margin: { l: 56, r: 16, t: 28, b: 48 }, paper_bgcolor: "rgba(0,0,0,0)",
    plot_bgcolor: "#fff", legend: { orientation: "h", y: -0.2 }, hovermode: "closest", ...extra,
  };
}

/** One line per job: gamma (y) against cumulative evaluations (x). */
export function curveTrace(job, points) {
  return {
    type: "scatter", mode: "lines+markers", name: job.method, meta: { role: "curve", job: job.id },
    x: points.map((p) => p.evaluations), y: points.map((p) => p.gamma),
    text: points.map((p) => `${job.method} #${p.seq} ${p.kind}<br>f = ${fmt(p.f)}`),
    hovertemplate: "%{text}<br>γ = %{y}<br>%{x} evals<extra></extra>",
    line: { color: methodColor(job.method), width: 2, shape: "hv" }, marker: { size: 4 },
  };
}

/** Where HYBRID fell back to stochastic search: points of kind "stochastic fallback". */
export function fallbackPoints(jobs, pointsByJob) {
  const out = [];
  for (const job of jobs) {
    for (const p of pointsByJob[job.id] || []) if (p.kind === "stochastic fallback") out.push({ job, point: p });
  }
  return out;
}

/** Where GRAD ends: points of kind "gradient failure", and GRAD's last point when it stopped "failed". */
export function gradEndPoints(jobs, pointsByJob) {
  const out = [];
  for (const job of jobs) {
    const pts = pointsByJob[job.id] || [];
    const marked = new Set();
    for (const p of pts) {
      if (p.kind === "gradient failure") {
        out.push({ job, point: p });
        marked.add(p.seq);
      }
    }
    const last = pts[pts.length - 1];
    if (job.method === "GRAD" && job.stop_reason === "failed" && last && !marked.has(last.seq)) {
      out.push({ job, point: last });
    }
  }
  return out;
}

function markerTrace(marks, name, role, marker) {
  return {
    type: "scatter", mode: "markers", name, meta: { role }, marker,
    x: marks.map((m) => m.point.evaluations), y: marks.map((m) => m.point.gamma),
    text: marks.map((m) => `${m.job.method}: ${name}`), hovertemplate: "%{text}<br>γ = %{y}<br>%{x} evals<extra></extra>",
  };
}

/** The comparison gamma: the experiment's option, else the task's. */
export function compareGammaOf(experiment, task) {
  const own = experiment?.options?.compare_gamma ?? experiment?.compare_gamma;
  return own ?? task?.compare_gamma ?? null;
}

/** Gamma against evaluations, one curve per job, with the red markers and the comparison line. */
export function gammaFigure({ jobs, points, compareGamma = null, gammaUnit = "", uirevision = "gamma" }) {
  const data = jobs.map((j) => curveTrace(j, points[j.id] || []));
  const fallbacks = fallbackPoints(jobs, points);
  if (fallbacks.length) {
    data.push(markerTrace(fallbacks, "stochastic fallback", "fallback",
      { symbol: "circle-open", color: MARK_RED, size: 12, line: { width: 2, color: MARK_RED } }));
  }
  const ends = gradEndPoints(jobs, points);
  if (ends.length) {
    data.push(markerTrace(ends, "GRAD ends", "grad-end", { symbol: "x", color: MARK_RED, size: 12 }));
  }
  const shapes = [];
  const annotations = [];
  if (compareGamma !== null && compareGamma !== undefined) {
    shapes.push({ type: "line", xref: "paper", x0: 0, x1: 1, yref: "y", y0: compareGamma, y1: compareGamma,
      line: { dash: "dash", color: "#555", width: 1.5 } });
    annotations.push({ xref: "paper", x: 1, xanchor: "right", yref: "y", y: compareGamma, yanchor: "bottom",
      text: `γ compare = ${fmt(compareGamma)}`, showarrow: false, font: { size: 11, color: "#555" } });
  }
  const layout = baseLayout(uirevision, {
    xaxis: { title: { text: "evaluations" }, rangemode: "tozero", zeroline: false },
    yaxis: { title: { text: gammaUnit ? `γ (${gammaUnit})` : "γ" }, zeroline: false },
    shapes, annotations,
  });
  return { data, layout };
}

/** How many points the curves plot (the live tests watch this grow). */
export function plottedPoints(figure) {
  return figure.data.filter((t) => t.meta?.role === "curve").reduce((n, t) => n + t.x.length, 0);
}

/**
 * Each method's final f at the comparison gamma as a ratio to HYBRID's (lower is better).
 * Rows keep `methods` order; a job with no f_compare (still running, or it never reached
 * the comparison gamma) has value null. Without HYBRID's value the raw f is given instead.
 */
export function compareRows(jobs, methods = null, baseline = "HYBRID") {
  const order = methods || jobs.map((j) => j.method);
  const byMethod = Object.fromEntries(jobs.map((j) => [j.method, j]));
  const base = byMethod[baseline]?.final?.f_compare;
  const ratio = Number.isFinite(base) && base > 0;
  const rows = order.filter((m) => byMethod[m]).map((m) => {
    const job = byMethod[m];
    const f = job.final?.f_compare;
    const has = Number.isFinite(f);
    let status = "done";
    if (!has) status = job.final ? "not reached" : job.state === "queued" || job.state === "running" ? job.state : "no result";
    return { method: m, job: job.id, evaluations: job.evaluations, f: has ? f : null,
      value: has ? (ratio ? f / base : f) : null, status };
  });
  return { rows, ratio, baseline };
}

function rowLabel(r, ratio) {
  const evals = `${r.evaluations} evals`;
  if (r.value === null) return `${r.status} · ${evals}`;
  return `${ratio ? `${fmt(r.value)}×` : `f = ${fmt(r.value)}`} · ${evals}`;
}

/** Horizontal bars, one per method, labelled with the ratio and the evaluation count. */
export function compareFigure({ jobs, methods = null, compareGamma = null, uirevision = "compare" }) {
  const { rows, ratio, baseline } = compareRows(jobs, methods);
  const data = [{
    type: "bar", orientation: "h", meta: { role: "compare" },
    y: rows.map((r) => r.method), x: rows.map((r) => r.value ?? 0),
    text: rows.map((r) => rowLabel(r, ratio)), textposition: "outside", cliponaxis: false,
    marker: { color: rows.map((r) => methodColor(r.method)) },
    hovertemplate: "%{y}: %{text}<extra></extra>",
  }];
  const where = compareGamma === null ? "the comparison γ" : `γ = ${fmt(compareGamma)}`;
  const title = ratio ? `f at ${where} relative to ${baseline} (lower is better)`
    : `f at ${where} (lower is better; no ${baseline} value to divide by)`;
  const max = Math.max(0, ...rows.map((r) => r.value ?? 0));
  const layout = baseLayout(uirevision, {
    margin: { l: 72, r: 24, t: 36, b: 40 }, showlegend: false,
    title: { text: title, font: { size: 13 }, x: 0, xanchor: "left" },
    xaxis: { title: { text: ratio ? `ratio to ${baseline}` : "f" }, rangemode: "tozero",
      range: [0, (max || 1) * 1.6] },
    yaxis: { autorange: "reversed", automargin: true },
    shapes: ratio ? [{ type: "line", xref: "x", x0: 1, x1: 1, yref: "paper", y0: 0, y1: 1,
      line: { dash: "dot", color: "#999", width: 1 } }] : [],
    height: 90 + 34 * rows.length,
  });
  return { data, layout, rows };
}

/** The controller's parameters against gamma along one job's path. */
export function parameterFigure({ points, parameters, gammaUnit = "", uirevision = "params", narrow = false }) {
  const names = parameters?.length ? parameters.map((p) => p.name) : Object.keys(points[0]?.theta || {});
  const units = Object.fromEntries((parameters || []).map((p) => [p.name, p.unit]));
  const data = names.map((name) => ({
    type: "scatter", mode: "lines+markers", name: units[name] ? `${name} (${units[name]})` : name,
    meta: { role: "parameter", parameter: name },
    x: points.map((p) => p.gamma), y: points.map((p) => p.theta[name]), marker: { size: 4 },
    hovertemplate: `${name}<br>γ = %{x}<br>%{y}<extra></extra>`,
  }));
  const layout = baseLayout(uirevision, {
    xaxis: { title: { text: gammaUnit ? `γ (${gammaUnit})` : "γ" } }, yaxis: { title: { text: "value" } },
    // on a phone the legend goes below, two names a row
    legend: narrow ? { orientation: "h", y: -0.25, font: { size: 10 } } : { orientation: "v", font: { size: 10 } },
    height: narrow ? 340 + 11 * data.length : 420,
  });
  return { data, layout };
}

// --- a region job's map (POST /api/regions): the box of gamma x the task's further axis

const ROLE_SYMBOLS = { spine: "diamond", rib: "circle", line: "circle" };

/** Merge a `region` event's points into a map's points: a point is (sub, i); a refined one replaces
 * its place. Returns a new array in (sub, i) order. */
export function mergeRegionPoints(points, fresh) {
  const byKey = new Map((points || []).map((p) => [`${p.sub}:${p.i}`, p]));
  for (const p of fresh || []) byKey.set(`${p.sub}:${p.i}`, p);
  return [...byKey.values()].sort((a, b) => a.sub - b.sub || a.i - b.i);
}

/** The region's map: x = gamma, y = the axis's value. Each sub-run's controllers joined in order
 * (spine, ribs, lines), every controller coloured by f; once finished, the dense check's cell centres
 * (done: green ring, not done: red cross); the box as a rectangle; `picked` as a star. */
/** What a region's map can colour its controllers by: f always; in a robust region also the share
 * of its step's scenarios each survived (`survived`, null where unknown). */
export const regionColourings = (view) => (view?.robust ? ["f", "survived"] : ["f"]);

export function regionFigure({ view, picked = null, uirevision = "region", colour = "f" }) {
  const [ga, va] = view.axes;
  const pts = view.points || [];
  const byRobustness = colour === "survived" && regionColourings(view).includes("survived");
  const subs = [...new Set(pts.map((p) => p.sub))];
  const data = subs.map((k) => {
    const own = pts.filter((p) => p.sub === k);
    return {
      type: "scatter", mode: "lines", name: `${own[0].role} ${k}`, showlegend: false, hoverinfo: "skip",
      meta: { role: "region-line", sub: k }, x: own.map((p) => p.gamma), y: own.map((p) => p.value),
      line: { color: own[0].role === "spine" ? "#555" : "#b8c4d6", width: own[0].role === "spine" ? 2 : 1 },
    };
  });
  data.push({
    type: "scatter", mode: "markers", name: "controllers", meta: { role: "region-points" },
    x: pts.map((p) => p.gamma), y: pts.map((p) => p.value),
    text: pts.map((p) => `${p.role} ${p.sub} #${p.i} ${p.kind}<br>f = ${fmt(p.f)}`
      + (p.survived === null || p.survived === undefined ? "" : `<br>survived ${Math.round(100 * p.survived)} % of its scenarios`)),
    customdata: pts.map((p) => [p.gamma, p.value]),
    hovertemplate: `%{text}<br>${ga.name} = %{x}<br>${va.name} = %{y}<extra></extra>`,
    marker: { size: 7, symbol: pts.map((p) => ROLE_SYMBOLS[p.role] || "circle"), line: { width: 0.5, color: "#333" },
      showscale: pts.length > 0, ...(byRobustness
        ? { color: pts.map((p) => p.survived ?? null), colorscale: [[0, MARK_RED], [0.5, "#f2b600"], [1, "#2ca02c"]], cmin: 0, cmax: 1,
          colorbar: { title: { text: "survived" }, thickness: 12, tickformat: ".0%" } }
        : { color: pts.map((p) => p.f), colorscale: "Viridis", reversescale: true,
          colorbar: { title: { text: "f" }, thickness: 12 } }) },
  });
  const cells = view.check?.cells || [];
  for (const done of [true, false]) {
    const own = cells.filter((c) => c.done === done);
    if (!own.length) continue;
    data.push({
      type: "scatter", mode: "markers", name: done ? "check: done" : "check: not done",
      meta: { role: "region-check", done }, x: own.map((c) => c.gamma), y: own.map((c) => c.value),
      text: own.map((c) => (done ? "interpolated controller does the task" : `not done: ${c.reason}`)),
      customdata: own.map((c) => [c.gamma, c.value]),
      hovertemplate: "%{text}<br>(%{x}, %{y})<extra></extra>",
      marker: done ? { symbol: "circle-open", size: 11, color: "#2ca02c", line: { width: 2 } }
        : { symbol: "x-thin-open", size: 11, color: MARK_RED, line: { width: 2 } },
    });
  }
  if (picked) {
    data.push({ type: "scatter", mode: "markers", name: "picked", meta: { role: "region-picked" },
      x: [picked.gamma], y: [picked.value], hoverinfo: "skip",
      marker: { symbol: "star", size: 16, color: "#ff7f0e", line: { width: 1, color: "#333" } } });
  }
  const unit = (a) => (a.unit ? ` (${a.unit})` : "");
  return {
    data,
    layout: baseLayout(uirevision, {
      xaxis: { title: { text: `${ga.name}${unit(ga)}` }, zeroline: false },
      yaxis: { title: { text: `${va.name}${unit(va)}` }, zeroline: false },
      shapes: [{ type: "rect", x0: ga.from, x1: ga.to, y0: va.from, y1: va.to, line: { color: "#999", dash: "dot" },
        fillcolor: "rgba(0,0,0,0)" }],
      legend: { orientation: "h", y: -0.22 },
    }),
  };
}
