// The experiment page, the paper's Figures 3-6: gamma against cumulative
// evaluations per method, growing live from the experiment's event stream,
// and each method's final f at the comparison gamma relative to HYBRID's.

import { pointsAfter } from "../api.js";
import { compareFigure, compareGammaOf, gammaFigure, plottedPoints } from "../figures.js";
import { ageOf, formatAge, isActive } from "../format.js";
import { addPoints, applyEvent, experimentState, initialRuns } from "../series.js";
import { coalesce, LIVE_TEXT, subscribe } from "../live.js";
import { clear, errorBox, h, loading, stateBadge } from "../dom.js";
import { jobCard } from "./run-cards.js";
import { mountPlot } from "./plot.js";

export function mountExperimentPage(el, { api, id, catalogue }) {
  let stopped = false;
  let close = () => {};
  let runs = null;
  let exp = null;
  clear(el).append(loading(`Loading experiment #${id}…`));

  const head = h("div", { class: "page-head" });
  const liveNote = h("span", { class: "live-note", dataset: { live: "" } });
  const meta = h("p", { class: "muted meta" });
  const cards = h("div", { class: "cards" });
  const gammaEl = h("div", { class: "plot", id: "gamma-plot", dataset: { points: "0" } });
  const compareEl = h("div", { class: "plot compare-plot", id: "compare-plot" });
  const gammaPlot = mountPlot(gammaEl);
  const comparePlot = mountPlot(compareEl);

  const jobs = () => exp.jobs.map((j) => runs.jobs[j.id]);
  const render = coalesce(() => {
    if (stopped) return;
    const tasks = (catalogue.tasksByCharacter || {})[exp.character] || catalogue.tasks;
    const task = tasks.find((t) => t.name === exp.task);
    const list = jobs();
    const compareGamma = compareGammaOf(exp, task);
    const state = experimentState(list);
    clear(head).append(h("h1", {}, `Experiment #${exp.id}: ${exp.task}${exp.character && exp.character !== "planar" ? ` · ${exp.character}` : ""}`), stateBadge(state), liveNote);
    meta.textContent = `${exp.methods.join(", ")} · budget ${exp.budget} evaluations each · seed ${exp.seed}`
      + ` · created ${formatAge(ageOf(exp.created_at))} ago`;
    clear(cards).append(...list.map((j) => jobCard(j)));
    const fig = gammaFigure({ jobs: list, points: runs.points, compareGamma, gammaUnit: task?.gamma_unit,
      uirevision: `experiment-${exp.id}` });
    gammaPlot.update(fig);
    gammaEl.dataset.points = String(plottedPoints(fig));
    comparePlot.update(compareFigure({ jobs: list, methods: exp.methods, compareGamma,
      uirevision: `compare-${exp.id}` }));
  });

  async function readPoints(jobId, after) {
    const pts = await pointsAfter(api, jobId, after);
    if (stopped) return;
    runs = addPoints(runs, jobId, pts);
    render();
  }

  // finals (f_compare, robustness) are not in the events: re-read the experiment when a job changes state
  let refetching = null;
  async function refetch() {
    if (refetching) return refetching;
    refetching = api.experiment(id).then((fresh) => {
      if (stopped) return;
      exp = fresh;
      runs = { ...runs, jobs: { ...runs.jobs, ...Object.fromEntries(fresh.jobs.map((j) => [j.id, j])) } };
      render();
    }).catch(() => {}).finally(() => { refetching = null; });
    return refetching;
  }

  function onEvent(type, data) {
    const out = applyEvent(runs, type, data);
    runs = out.runs;
    if (out.fetchAfter !== null) readPoints(data.job.id, out.fetchAfter);
    if (out.stateChanged) refetch();
    render();
  }

  async function start() {
    try {
      exp = await api.experiment(id);
      runs = initialRuns(exp.jobs);
      const read = await Promise.all(exp.jobs.map((j) => pointsAfter(api, j.id)));
      exp.jobs.forEach((j, i) => { runs = addPoints(runs, j.id, read[i]); });
    } catch (err) {
      if (!stopped) clear(el).append(errorBox(err, () => { clear(el).append(loading()); start(); }));
      return;
    }
    if (stopped) return;
    clear(el).append(head, meta, cards,
      h("section", { class: "figure" }, h("h2", {}, "γ reached against evaluations"),
        h("p", { class: "muted legend-note" }, "Red circles: HYBRID falls back to stochastic search. Red ×: GRAD ends. "
          + "Dashed line: the comparison γ."), gammaEl),
      h("section", { class: "figure" }, h("h2", {}, "Final quality"), compareEl));
    render();
    if (isActive(exp.state)) {
      liveNote.textContent = "connecting…";
      close = subscribe(api.eventsUrl("experiments", id), {
        onEvent,
        onStatus: (s) => {
          liveNote.textContent = LIVE_TEXT[s] ?? "";
          liveNote.dataset.live = s;
          if (s === "ended") refetch();
        },
      });
    }
  }

  start();
  return () => {
    stopped = true;
    close();
    gammaPlot.destroy();
    comparePlot.destroy();
  };
}
