// The dashboard: loads the catalogue once, then mounts the page the hash names.

import { createApi } from "./api.js";
import { robustRules, schemaDefaults } from "./forms.js";
import { registerMethods } from "./figures.js";
import { parseRoute } from "./router.js";
import { clear, empty, errorBox, h, loading } from "./dom.js";
import { mountJobList } from "./components/job-list.js";
import { mountNewRun } from "./components/new-run.js";
import { mountNewRegion } from "./components/new-region.js";
import { mountExperimentPage } from "./components/experiment-page.js";
import { mountJobPage } from "./components/job-page.js";

const app = document.getElementById("app");
const banner = document.getElementById("banner");
let unmount = () => {};
let catalogue = null;
let probe = null;

function setReachable(ok) {
  banner.hidden = ok;
  if (ok) {
    clearInterval(probe);
    probe = null;
  } else if (!probe) {
    banner.textContent = "The Stepstone server cannot be reached; retrying…";
    probe = setInterval(() => api.health().then(route, () => {}), 3000);
  }
}

const api = createApi({ onReachable: setReachable });

async function loadCatalogue() {
  const [characters, methods, openapi] = await Promise.all([
    api.characters().catch(() => [{ name: "planar" }]), api.methods(), api.openapi().catch(() => null)]);
  // each character has its own parameter sets (and may have its own task defaults)
  const lists = await Promise.all(characters.map((c) => api.tasks(c.name)));
  const tasksByCharacter = Object.fromEntries(characters.map((c, i) => [c.name, lists[i]]));
  registerMethods(methods);
  return { tasks: tasksByCharacter.planar || lists[0], tasksByCharacter, characters, methods,
    defaults: schemaDefaults(openapi), robustRules: robustRules(openapi) };
}

const PAGES = {
  runs: (el, ctx) => mountJobList(el, ctx),
  new: (el, ctx) => mountNewRun(el, ctx),
  newRegion: (el, ctx) => mountNewRegion(el, ctx),
  experiment: (el, ctx) => mountExperimentPage(el, ctx),
  job: (el, ctx) => mountJobPage(el, ctx),
  notfound: (el) => { clear(el).append(empty("No such page.", h("a", { href: "#/" }, "Back to the runs"))); return () => {}; },
};

function navigate(href) {
  location.hash = href.replace(/^#/, "");
}

async function route() {
  unmount();
  unmount = () => {};
  const r = parseRoute(location.hash);
  for (const a of document.querySelectorAll("nav a[data-page]")) a.classList.toggle("active", a.dataset.page === r.page);
  if (!catalogue) {
    clear(app).append(loading("Connecting to the Stepstone server…"));
    try {
      catalogue = await loadCatalogue();
    } catch (err) {
      clear(app).append(errorBox(err, route));
      return;
    }
  }
  unmount = PAGES[r.page](app, { api, catalogue, navigate, params: r.params, id: r.id }) || (() => {});
}

document.getElementById("token-button").addEventListener("click", () => {
  const t = prompt("API token for state-changing requests (empty to clear):", api.token());
  if (t !== null) api.setToken(t.trim());
});
window.addEventListener("hashchange", route);
route();
