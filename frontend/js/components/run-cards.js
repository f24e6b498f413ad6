// Summary cards of jobs (used by the experiment page and the job page).

import { jobHref } from "../router.js";
import { completionFacts, evalFraction, fmt, gammaFraction, progressTexts } from "../format.js";
import { bar, h, stateBadge } from "../dom.js";
import { methodColor } from "../figures.js";

export function jobCard(job, { link = true } = {}) {
  const t = progressTexts(job);
  const title = link ? h("a", { href: jobHref(job.id) }, `${job.method} · job #${job.id}`) : `${job.method} · job #${job.id}`;
  const facts = [job.stop_reason ? `stopped: ${job.stop_reason}` : null,
    job.best_f !== null && job.best_f !== undefined ? `f = ${fmt(job.best_f)}` : null,
    job.final?.f_compare !== null && job.final?.f_compare !== undefined ? `f at γ compare = ${fmt(job.final.f_compare)}` : null,
    job.final?.robustness ? `robust in ${Math.round(job.final.robustness.share * 100)}% of perturbed runs` : null,
    ...completionFacts(job.final),
    job.cancel_requested && job.state === "running" ? "cancelling…" : null].filter(Boolean);
  return h("div", { class: "card job-card", dataset: { job: job.id, method: job.method, state: job.state },
    style: `border-left-color:${methodColor(job.method)}` },
  h("div", { class: "card-head" }, h("strong", {}, title), stateBadge(job.state)),
  bar(gammaFraction(job), t.gamma, "gamma"), bar(evalFraction(job), t.evals, "evals"),
  facts.length ? h("p", { class: "facts" }, facts.join(" · ")) : null,
  job.state === "failed" && job.failure_reason ? h("p", { class: "failure" }, `Failed: ${job.failure_reason}`) : null);
}
