// The runs page: experiments and jobs with their progress, filtered by state, task, method and
// character (by the server, so the counts are right), the jobs a page at a time.

import { jobHref, experimentHref, runsHref } from "../router.js";
import { ageOf, evalFraction, formatAge, gammaFraction, isActive, progressTexts } from "../format.js";
import { bar, clear, empty, errorBox, h, loading, stateBadge } from "../dom.js";
import { PAGE_SIZE, filtersOf, offsetOf, pageOf } from "../paging.js";

const STATES = ["queued", "running", "finished", "failed", "cancelled"];
const POLL_MS = 2500;

function select(name, label, values, current, onchange) {
  return h("label", { class: "filter" }, label,
    h("select", { name, onchange },
      h("option", { value: "" }, "all"),
      values.map((v) => h("option", { value: v, selected: v === current }, v))));
}

function progressCells(job) {
  const t = progressTexts(job);
  return [h("td", { class: "progress-cell" }, bar(gammaFraction(job), t.gamma, "gamma")),
    h("td", { class: "progress-cell" }, bar(evalFraction(job), t.evals, "evals"))];
}

function jobRow(job) {
  return h("tr", { dataset: { job: job.id } },
    h("td", {}, h("a", { href: jobHref(job.id) }, `#${job.id}`)),
    h("td", {}, stateBadge(job.state)),
    h("td", {}, job.character && job.character !== "planar" ? `${job.task} (${job.character})` : job.task),
    h("td", {}, job.kind === "region" ? `${job.method} · region (${job.region?.axis})` : job.method),
    ...progressCells(job),
    h("td", { class: "age" }, formatAge(job.age_s)),
    h("td", {}, job.experiment_id ? h("a", { href: experimentHref(job.experiment_id) }, `exp #${job.experiment_id}`) : ""));
}

function experimentRow(exp) {
  const jobs = exp.jobs;
  const n = (f) => jobs.reduce((s, j) => s + f(j), 0) / Math.max(1, jobs.length);
  const evals = jobs.reduce((s, j) => s + j.evaluations, 0);
  const budget = jobs.reduce((s, j) => s + j.budget, 0);
  return h("tr", { dataset: { experiment: exp.id } },
    h("td", {}, h("a", { href: experimentHref(exp.id) }, `exp #${exp.id}`)),
    h("td", {}, stateBadge(exp.state)),
    h("td", {}, exp.character && exp.character !== "planar" ? `${exp.task} (${exp.character})` : exp.task),
    h("td", {}, exp.methods.join(", ")),
    h("td", { class: "progress-cell" }, bar(n(gammaFraction), "γ progress (mean)", "gamma")),
    h("td", { class: "progress-cell" }, bar(evalFraction({ evaluations: evals, budget }), `${evals} of ${budget} evals`, "evals")),
    h("td", { class: "age" }, formatAge(ageOf(exp.created_at))));
}

function table(head, rows) {
  return h("div", { class: "table-wrap" }, h("table", { class: "runs" },
    h("thead", {}, h("tr", {}, head.map((c) => h("th", {}, c)))), h("tbody", {}, rows)));
}

/** Prev / next with where this page is ("51–100 of 230"). */
function pager(page, go) {
  return h("nav", { class: "pager", "aria-label": "job pages" },
    h("button", { type: "button", class: "pager-prev", disabled: page.prev === null, onclick: () => go(page.prev) },
      "‹ Previous"),
    h("span", { class: "pager-text" }, page.text),
    h("button", { type: "button", class: "pager-next", disabled: page.next === null, onclick: () => go(page.next) },
      "Next ›"));
}

export function mountJobList(el, { api, params, catalogue }) {
  const filters = filtersOf(params);
  let offset = offsetOf(params, PAGE_SIZE);
  let timer = null;
  let stopped = false;
  const body = h("div", { class: "runs-body" }, loading("Loading runs…"));
  const show = () => {
    history.replaceState(null, "", runsHref({ ...filters, offset: offset || "" }));
    refresh();
  };
  const setFilter = (key) => (e) => {
    filters[key] = e.target.value;
    offset = 0;  // a new filter starts at its first page
    show();
  };
  const go = (o) => {
    offset = o;
    show();
  };
  const characters = (catalogue.characters || []).map((c) => c.name);
  clear(el).append(
    h("div", { class: "page-head" }, h("h1", {}, "Runs"), h("a", { class: "button primary", href: "#/new" }, "New run")),
    h("form", { class: "filters", onsubmit: (e) => e.preventDefault() },
      select("state", "State", STATES, filters.state, setFilter("state")),
      select("task", "Task", catalogue.tasks.map((t) => t.name), filters.task, setFilter("task")),
      select("method", "Method", catalogue.methods.map((m) => m.name), filters.method, setFilter("method")),
      characters.length > 1 ? select("character", "Character", characters, filters.character, setFilter("character"))
        : null),
    body);

  async function refresh() {
    clearTimeout(timer);
    try {
      const [jobs, exps] = await Promise.all([api.jobs({ ...filters, limit: PAGE_SIZE, offset: offset || null }),
        api.experiments({ ...filters, limit: PAGE_SIZE })]);
      if (stopped) return;
      render(jobs, exps);
      const live = jobs.data.some((j) => isActive(j.state)) || exps.data.some((e) => isActive(e.state));
      timer = setTimeout(refresh, live ? POLL_MS : POLL_MS * 4);
    } catch (err) {
      if (stopped) return;
      clear(body).append(errorBox(err, refresh));
      timer = setTimeout(refresh, POLL_MS * 2);
    }
  }

  function render(jobs, exps) {
    const filtered = Object.values(filters).some(Boolean);
    const parts = [];
    if (exps.data.length) {
      parts.push(h("h2", {}, `Experiments (${exps.count})`),
        table(["", "state", "task", "methods", "γ", "evaluations", "age"], exps.data.map(experimentRow)));
      if (exps.count > exps.data.length) parts.push(h("p", { class: "muted" }, `Showing the newest ${exps.data.length}.`));
    }
    const page = pageOf(jobs);
    parts.push(h("h2", {}, `Jobs (${jobs.count})`));
    if (jobs.data.length) {
      parts.push(table(["", "state", "task", "method", "γ reached / target", "evaluations / budget", "age", ""],
        jobs.data.map(jobRow)));
    } else if (jobs.count > 0) {
      parts.push(empty("No jobs on this page."));
    } else {
      parts.push(filtered ? empty("No jobs match these filters.")
        : empty("No jobs yet.", h("a", { class: "button primary", href: "#/new" }, "Start a run")));
    }
    if (page.prev !== null || page.next !== null) parts.push(pager(page, go));
    clear(body).append(...parts);
  }

  refresh();
  return () => {
    stopped = true;
    clearTimeout(timer);
  };
}
