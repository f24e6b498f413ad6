// The job page: progress and actions (cancel, resume, download), the path as
// a table and as plots (gamma against evaluations, parameters against gamma),
// the motion replay, and a course walked with the path's controllers (components/course.js).
// A region job's page is components/region-page.js.
// Live from the job's event stream while it runs.

import { pointsAfter } from "../api.js";
import { parseNumber } from "../forms.js";
import { gammaFigure, parameterFigure, plottedPoints } from "../figures.js";
import { fmt, isActive, robustnessRows, robustSummary } from "../format.js";
import { addPoints, applyEvent, initialRuns, lastSeq } from "../series.js";
import { coalesce, LIVE_TEXT, subscribe } from "../live.js";
import { experimentHref } from "../router.js";
import { clear, empty, errorBox, h, loading, stateBadge } from "../dom.js";
import { jobCard } from "./run-cards.js";
import { mountPlot } from "./plot.js";
import { mountReplay } from "./replay.js";
import { mountCourse } from "./course.js";
import { mountRegionPage } from "./region-page.js";

function pointRow(p) {
  return h("tr", { dataset: { seq: p.seq, kind: p.kind } },
    h("td", {}, String(p.seq)), h("td", {}, h("span", { class: `kind kind-${p.kind.replace(/\s+/g, "-")}` }, p.kind)),
    h("td", {}, fmt(p.gamma, 4)), h("td", {}, fmt(p.f, 4)), h("td", {}, String(p.evaluations)),
    h("td", {}, String(p.simulations)), h("td", {}, fmt(p.wall_s)));
}

export function mountJobPage(el, { api, id, catalogue }) {
  let stopped = false;
  let close = null;  // the event stream, while one is open
  let runs = null;
  let replay = null;
  let course = null;  // the course panel, once mounted (only for a task with courses)
  let courses = [];  // GET /api/courses
  let shownRows = -1;
  let lastEvent = 0;
  clear(el).append(loading(`Loading job #${id}…`));

  const head = h("div", { class: "page-head" });
  const card = h("div", { class: "cards" });
  const actions = h("div", { class: "actions job-actions" });
  const message = h("div", { class: "action-message", role: "alert" });
  const gammaEl = h("div", { class: "plot", id: "job-gamma-plot", dataset: { points: "0" } });
  const paramEl = h("div", { class: "plot", id: "param-plot" });
  const replayEl = h("div", { id: "replay" });
  const courseEl = h("section", { class: "course-panel", id: "course-panel", "aria-label": "course" });
  const tbody = h("tbody");
  const pathSection = h("section", { class: "figure" });
  const gammaPlot = mountPlot(gammaEl);
  const paramPlot = mountPlot(paramEl);
  const liveNote = h("span", { class: "live-note" });
  const robustEl = h("section", { class: "figure", id: "robustness-kinds", hidden: true });
  const optionsEl = h("p", { class: "job-options muted", id: "job-options", hidden: true });  // the options worth a line

  const job = () => runs.jobs[id];
  const points = () => runs.points[id];
  const task = () => ((catalogue.tasksByCharacter || {})[job().character] || catalogue.tasks)
    .find((t) => t.name === job().task);

  async function act(label, fn) {
    message.textContent = "";
    try {
      const fresh = await fn();
      runs = { ...runs, jobs: { [id]: { ...job(), ...fresh } } };
      render();
      if (isActive(fresh.state) && !close) follow();
    } catch (err) {
      message.textContent = `${label} failed: ${err.message}`;
    }
  }

  function renderActions(j) {
    const budget = h("input", { type: "number", min: String(j.budget + 1), placeholder: `budget > ${j.budget}`,
      class: "resume-budget", "aria-label": "new budget", id: "resume-budget" });
    const canResume = ["cancelled", "failed", "finished"].includes(j.state);
    clear(actions).append(
      h("button", { type: "button", id: "cancel-job", class: "danger", disabled: !isActive(j.state) || j.cancel_requested,
        onclick: () => act("Cancel", () => api.cancel(id)) }, j.cancel_requested && isActive(j.state) ? "Cancelling…" : "Cancel"),
      canResume ? h("span", { class: "resume" },
        j.state === "finished" ? budget : null,
        h("button", { type: "button", id: "resume-job",
          onclick: () => act("Resume", () => api.resume(id, parseNumber(budget.value))) }, "Resume"))
        : null,
      h("a", { class: "button", id: "download-path", href: api.pathUrl(id), download: "" }, "Download path JSON"));
  }

  function renderRobustness(j) {
    const rows = robustnessRows(j.final?.robustness_report);
    robustEl.hidden = !rows;
    if (!rows) return;
    const td = (c) => h("td", { class: c.share === null ? "" : c.share >= 0.8 ? "ok" : "failed",
      title: c.share === null ? "" : `${Math.round(100 * c.share)}%` }, c.text);
    const r = j.final.robustness_report;
    clear(robustEl).append(h("h2", {}, "Robustness per kind"),
      h("p", { class: "muted" }, `The final controller at γ = ${fmt(r.gamma)} under ${r.runs} perturbed runs `
        + `(seed ${r.seed}): survived / runs, per kind of perturbation and magnitude.`),
      h("div", { class: "table-wrap" }, h("table", { id: "robustness-table" },
        h("thead", {}, h("tr", {}, ["perturbation", "small", "large", "both"].map((c) => h("th", {}, c)))),
        h("tbody", {}, ...rows.map((row) => h("tr", { dataset: { kind: row.kind } },
          h("th", {}, row.kind), td(row.small), td(row.large), td(row.both)))))));
  }

  function renderTable() {
    const pts = points();
    for (const p of pts) if (p.seq > shownRows) tbody.append(pointRow(p));
    shownRows = lastSeq(pts);
  }

  const render = coalesce(() => {
    if (stopped) return;
    const j = job();
    const pts = points();
    clear(head).append(h("h1", {}, `Job #${j.id}: ${j.task} · ${j.method}${j.character && j.character !== "planar" ? ` · ${j.character}` : ""}`), stateBadge(j.state), liveNote);
    if (j.experiment_id) head.append(h("a", { class: "muted", href: experimentHref(j.experiment_id) }, `experiment #${j.experiment_id}`));
    clear(card).append(jobCard(j, { link: false }));
    const robust = robustSummary(j.options);
    optionsEl.textContent = robust || "";
    optionsEl.hidden = !robust;
    renderActions(j);
    renderRobustness(j);
    if (!pts.length) {
      clear(pathSection).append(isActive(j.state) ? loading("Waiting for the first path point…")
        : empty("This job has no path points."));
      return;
    }
    if (!pathSection.contains(gammaEl)) {
      clear(pathSection).append(
        h("h2", {}, "γ reached against evaluations"), gammaEl,
        h("h2", {}, "Parameters against γ"), paramEl,
        h("h2", {}, "Replay"), replayEl,
        ...(courses.some((c) => c.task === j.task) ? [h("h2", {}, "Course"), courseEl] : []),
        h("h2", {}, "Path"), h("div", { class: "table-wrap path-table" }, h("table", { id: "path-table" },
          h("thead", {}, h("tr", {}, ["seq", "kind", "γ", "f", "evaluations", "simulations", "wall s"].map((c) => h("th", {}, c)))),
          tbody)));
    }
    const fig = gammaFigure({ jobs: [j], points: runs.points, gammaUnit: j.gamma_unit, uirevision: `job-${id}` });
    gammaPlot.update(fig);
    gammaEl.dataset.points = String(plottedPoints(fig));
    paramPlot.update(parameterFigure({ points: pts, parameters: task()?.parameters, gammaUnit: j.gamma_unit,
      uirevision: `params-${id}`, narrow: paramEl.clientWidth < 560 }));
    renderTable();
    if (!replay) replay = mountReplay(replayEl, { api, job: j, points: pts });
    else replay.setPoints(pts);
    if (!course && pathSection.contains(courseEl)) course = mountCourse(courseEl, { api, job: j, courses });
  });

  async function readPoints(after) {
    const pts = await pointsAfter(api, id, after);
    if (stopped) return;
    runs = addPoints(runs, id, pts);
    render();
  }

  function follow() {
    liveNote.textContent = "connecting…";
    close = subscribe(api.eventsUrl("jobs", id, lastEvent), {
      onEvent: (type, data) => {
        lastEvent = Math.max(lastEvent, data.event_id || 0);
        const out = applyEvent(runs, type, data);
        runs = out.runs;
        if (out.fetchAfter !== null) readPoints(out.fetchAfter);
        render();
      },
      onStatus: async (s) => {
        liveNote.textContent = LIVE_TEXT[s] ?? "";
        if (s === "ended") {  // the final report is not in the events
          close = null;
          const fresh = await api.job(id).catch(() => null);
          if (fresh && !stopped) {
            runs = { ...runs, jobs: { [id]: fresh } };
            await readPoints(lastSeq(points()));
          }
        }
      },
    });
  }

  let region = null;  // a region job's page, which this one hands over to

  async function start() {
    try {
      const j = await api.job(id);
      if (j.kind === "region") {
        if (!stopped) region = mountRegionPage(el, { api, id, job: j });
        return;
      }
      const [pts, listed] = await Promise.all([pointsAfter(api, id), api.courses().catch(() => [])]);
      runs = addPoints(initialRuns([j]), id, pts);
      courses = Array.isArray(listed) ? listed : [];
    } catch (err) {
      if (!stopped) clear(el).append(errorBox(err, () => { clear(el).append(loading()); start(); }));
      return;
    }
    if (stopped) return;
    clear(el).append(head, card, optionsEl, actions, message, robustEl, pathSection);
    render();
    if (isActive(job().state)) follow();
  }

  start();
  return () => {
    stopped = true;
    region?.();
    close?.();
    replay?.destroy();
    course?.destroy();
    gammaPlot.destroy();
    paramPlot.destroy();
  };
}
