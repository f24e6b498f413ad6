// A region job's page (POST /api/regions): progress and actions, the region as a 2-D map (gamma
// against the task's further axis, every controller coloured by f, or in a robust region by the
// share of its scenarios it survived) growing live from the job's
// `region` events, each sub-run's progress, the dense check once finished, and a replay of the
// controller at a point picked on the map (theta(gamma, value), simulated by the server).

import { mergeRegionPoints, regionColourings, regionFigure } from "../figures.js";
import { fmt, isActive } from "../format.js";
import { parseNumber } from "../forms.js";
import { coalesce, LIVE_TEXT, subscribe } from "../live.js";
import { clear, errorBox, h, loading, stateBadge } from "../dom.js";
import { jobCard } from "./run-cards.js";
import { mountPlot } from "./plot.js";
import { createPlayer, showChecks } from "./replay.js";
import { mountVideo } from "./video.js";

function subrunRow(s, k, axes) {
  const along = s.along === "gamma" ? axes[0].name : s.along;
  const other = s.along === "gamma" ? axes[1].name : axes[0].name;
  return h("tr", { dataset: { sub: k, role: s.role, finished: String(s.finished) } },
    h("td", {}, String(k)), h("td", {}, s.round ? `${s.role} (refinement ${s.round})` : s.role), h("td", {}, `${along} from ${fmt(s.start)} to ${fmt(s.target)}`),
    h("td", {}, `${other} = ${fmt(s.at)}`),
    h("td", {}, s.reached === null ? "—" : fmt(s.reached, 4)), h("td", {}, String(s.budget)),
    h("td", {}, s.finished ? (s.stop_reason || "ended") : s.reached === null ? "waiting" : "running"));
}

/** How the page's θ(γ, value) is made between two lines (the API's `interpolation`). */
function interpolationText(view) {
  if ((view.interpolation || "linear") === "linear") return "θ(γ, value): blended linearly between the two lines around a point.";
  return `θ(γ, value): the controller of the rib before the point, nearer γ0, each of whose controllers also does the task `
    + `${view.gamma_margin} farther along γ (γ margin).`;
}

export function mountRegionPage(el, { api, id, job: first }) {
  let stopped = false;
  let close = null;
  let job = first;
  let view = null;
  let picked = null;
  let colour = "f";
  let lastEvent = 0;
  let request = 0;
  clear(el).append(loading(`Loading region #${id}…`));

  const head = h("div", { class: "page-head" });
  const card = h("div", { class: "cards" });
  const actions = h("div", { class: "actions job-actions" });
  const message = h("div", { class: "action-message", role: "alert" });
  const liveNote = h("span", { class: "live-note" });
  const mapEl = h("div", { class: "plot region-map", id: "region-map", dataset: { points: "0", cells: "0" } });
  const mapPlot = mountPlot(mapEl);
  const summary = h("p", { class: "muted", id: "region-summary" });
  const colourSelect = h("select", { id: "region-colour", "aria-label": "colour the controllers by",
    onchange: () => { colour = colourSelect.value; render(); } },
    h("option", { value: "f" }, "f"), h("option", { value: "survived" }, "robustness: share of its scenarios survived"));
  const colourRow = h("label", { class: "region-colour", hidden: true }, "Colour by ", colourSelect);
  const checkEl = h("p", { id: "region-check", hidden: true });
  const subBody = h("tbody");
  const gammaIn = h("input", { type: "number", step: "any", id: "region-gamma", "aria-label": "gamma" });
  const valueIn = h("input", { type: "number", step: "any", id: "region-value", "aria-label": "axis value" });
  const status = h("p", { class: "replay-status", id: "replay-status", role: "status" }, "Pick a point on the map.");
  const checks = h("table", { class: "replay-checks", id: "replay-checks", "aria-label": "completion checks" });
  const player = createPlayer({ id: "replay-canvas", character: first.character });
  const videoEl = h("section", { class: "replay-video-panel", id: "replay-video-panel", "aria-label": "video" },
    h("h3", {}, "Video"));
  let videoPanel = null;
  const replayButton = h("button", { type: "button", id: "region-replay", onclick: () => pick(
    parseNumber(gammaIn.value), parseNumber(valueIn.value)) }, "Replay");

  async function pick(gamma, value) {
    if (gamma === null || value === null || !view) return;
    const mine = ++request;
    picked = { gamma, value };
    gammaIn.value = String(gamma);
    valueIn.value = String(value);
    videoPanel?.setPoint(gamma, value);
    render();
    const [ga, va] = view.axes;
    const where = `${ga.name} = ${fmt(gamma)} ${ga.unit}, ${va.name} = ${fmt(value)} ${va.unit}`;
    status.className = "replay-status loading";
    status.textContent = `Simulating θ(${where})…`;
    try {
      const m = await api.regionMotion(id, gamma, value);
      if (stopped || mine !== request) return;
      player.setMotion(m);
      player.canvas.dataset.gamma = String(m.gamma);
      player.canvas.dataset.value = String(m.value);
      const r = m.result || {};
      status.className = `replay-status ${r.failed ? "failed" : "ok"}`;
      status.textContent = `${where}: ${r.failed ? `fails (${r.reason})` : "task done"} · ${r.steps ?? "?"} steps`
        + ` · f = ${fmt(r.f)}`;
      showChecks(checks, m.inspect);
    } catch (err) {
      if (stopped || mine !== request) return;
      status.className = "replay-status failed";
      status.textContent = `Could not replay ${where}: ${err.message}`;
    }
  }

  async function act(label, fn) {
    message.textContent = "";
    try {
      job = { ...job, ...(await fn()) };
      render();
      if (isActive(job.state) && !close) follow();
    } catch (err) {
      message.textContent = `${label} failed: ${err.message}`;
    }
  }

  const render = coalesce(() => {
    if (stopped || !view) return;
    clear(head).append(h("h1", {}, `Region #${job.id}: ${job.task} · ${job.method} · ${view.axes[0].name} × ${view.axes[1].name}`),
      stateBadge(job.state), liveNote);
    clear(card).append(jobCard(job, { link: false }));
    clear(actions).append(...[
      h("button", { type: "button", id: "cancel-job", class: "danger", disabled: !isActive(job.state) || job.cancel_requested,
        onclick: () => act("Cancel", () => api.cancel(id)) }, "Cancel"),
      ["cancelled", "failed"].includes(job.state)
        ? h("button", { type: "button", id: "resume-job", onclick: () => act("Resume", () => api.resume(id)) }, "Resume") : null,
      h("a", { class: "button", id: "download-region", href: api.regionUrl(id), download: "" }, "Download region JSON")].filter(Boolean));
    colourRow.hidden = !regionColourings(view).includes("survived");
    const fig = regionFigure({ view, picked, colour, uirevision: `region-${id}` });
    mapPlot.update(fig);
    bindClicks();
    mapEl.dataset.points = String((view.points || []).length);
    mapEl.dataset.cells = String(view.check?.cells?.length || 0);
    const lines = view.subruns.filter((s) => s.role !== "spine");
    const rounds = view.refinement || [];
    const refined = rounds.reduce((n, r) => n + r.added.length, 0);
    const extended = rounds.reduce((n, r) => n + (r.extended || []).length, 0);
    summary.textContent = `${view.points.length} controllers so far on ${view.subruns.length} sub-runs (${view.strategy}`
      + `${lines.length ? `, ${lines.length} ${lines[0].role}s` : ""}); ${view.evaluations} of ${view.budget} evaluations.`
      + (view.refine ? ` Refinement: ${rounds.length} of ${view.refine} rounds run, ${refined} rib pairs added`
        + (view.extend_ribs ? `, ${extended} ribs that ran out of budget continued.` : ".") : "")
      + ` ${interpolationText(view)}`;
    const c = view.check;
    checkEl.hidden = !c;
    if (c) {
      checkEl.className = c.share_done >= 0.95 ? "ok" : "failed";
      checkEl.textContent = `Dense check: the interpolated controller does the task at ${c.done} of ${c.centres} cell centres`
        + ` (${Math.round(100 * c.share_done)} %; ${c.reached} reached by the family)`
        + (c.spot ? ` and at ${c.spot.done} of ${c.spot.points} random points (${Math.round(100 * c.spot.share_done)} %).` : ".");
    }
    clear(subBody).append(...view.subruns.map((s, k) => subrunRow(s, k, view.axes)));
  });

  function bindClicks() {  // Plotly gives the plot's div `on` once it has drawn it
    if (typeof mapEl.on !== "function" || mapEl.dataset.bound) return;
    mapEl.dataset.bound = "1";
    mapEl.on("plotly_click", (e) => {
      const pt = e?.points?.[0];
      if (pt && Array.isArray(pt.customdata)) pick(pt.customdata[0], pt.customdata[1]);
    });
  }

  async function refresh() {
    const [j, v] = await Promise.all([api.job(id), api.region(id)]);
    if (stopped) return;
    job = j;
    view = v;
    render();
  }

  function follow() {
    liveNote.textContent = "connecting…";
    close = subscribe(api.eventsUrl("jobs", id, lastEvent), {
      onEvent: (type, data) => {
        lastEvent = Math.max(lastEvent, data.event_id || 0);
        if (data.job) job = { ...job, ...data.job };
        if (type === "region" && view) view = { ...view, points: mergeRegionPoints(view.points, data.points) };
        if (type === "state" && view) refresh().catch(() => {});  // a state change: sub-runs, budget, check
        render();
      },
      onStatus: async (s) => {
        liveNote.textContent = LIVE_TEXT[s] ?? "";
        if (s === "ended") {
          close = null;
          await refresh().catch(() => {});
        }
      },
    });
  }

  async function start() {
    try {
      view = await api.region(id);
    } catch (err) {
      if (!stopped) clear(el).append(errorBox(err, () => { clear(el).append(loading()); start(); }));
      return;
    }
    if (stopped) return;
    const [ga, va] = view.axes;
    videoPanel = mountVideo(videoEl, { api, job: { ...job, gamma_unit: ga.unit }, axis: va });
    clear(el).append(head, card, actions, message,
      h("section", { class: "figure" },
        h("h2", {}, `The region: ${ga.name} × ${va.title || va.name}`),
        h("p", { class: "muted" }, "Every controller of the spine, ribs or lines, coloured by f (in a robust region,"
          + " or by the share of its step's perturbed scenarios it survived); once the job has"
          + " finished, rings and crosses mark where the interpolated controller θ(γ, value) does the task at the"
          + " cell centres and where not. Click a point to replay it."),
        summary, colourRow, mapEl, checkEl,
        h("h2", {}, "Replay at a point"),
        h("div", { class: "replay-layout" }, h("div", { class: "replay" }, player.canvas,
          h("div", { class: "replay-controls" }, player.play,
            h("label", {}, `${ga.name} `, gammaIn), h("label", {}, `${va.name} `, valueIn), replayButton, player.views),
          status, checks), videoEl),
        h("h2", {}, "Sub-runs"),
        h("div", { class: "table-wrap" }, h("table", { id: "region-subruns" },
          h("thead", {}, h("tr", {}, ["#", "role", "along", "at", "reached", "budget", "state"].map((c) => h("th", {}, c)))),
          subBody))));
    render();
    if (isActive(job.state)) follow();
  }

  start();
  return () => {
    stopped = true;
    close?.();
    player.destroy();
    videoPanel?.destroy();
    mapPlot.destroy();
  };
}
