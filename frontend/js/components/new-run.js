// The new-run form: one method makes a job, several an experiment. Advanced
// options are prefilled with the task's defaults; robust evaluation is its own
// group, off by default. The robust fields are checked against the server's
// bounds before sending; the API's validation messages, and those checks',
// appear next to the fields they name.

import { buildRun, checkRun, fieldErrors, hasErrors, OPTION_FIELDS, optionDefaults, ROBUST_FIELDS, robustDefaults,
  robustRules } from "../forms.js";
import { experimentHref, jobHref } from "../router.js";
import { clear, h } from "../dom.js";
import { field, numberInput, robustGroup, showFieldErrors } from "./fields.js";

const FIELDS = ["task", "character", "methods", "budget", "seed", ...OPTION_FIELDS.map((f) => `options.${f.key}`),
  "options.robust", ...ROBUST_FIELDS.map((f) => `options.robust.${f.key}`)];

export function mountNewRun(el, { api, catalogue, params, navigate }) {
  const { methods, defaults } = catalogue;
  const characters = catalogue.characters || [{ name: "planar" }];
  const byCharacter = catalogue.tasksByCharacter || { planar: catalogue.tasks };
  const characterSelect = h("select", { id: "f-character", name: "character" },
    characters.map((c) => h("option", { value: c.name, selected: c.name === (params.character || "planar"),
      title: c.description || "" }, c.name === "3d" ? "3D biped" : c.name)));
  const tasksOf = () => byCharacter[characterSelect.value] || catalogue.tasks;
  let tasks = tasksOf();
  const chosen = new Set((params.methods || "STOC2,HYBRID,GRAD").split(",").filter((m) => methods.some((x) => x.name === m)));
  const taskSelect = h("select", { id: "f-task", name: "task" },
    tasks.map((t) => h("option", { value: t.name, selected: t.name === (params.task || "HILL") }, `${t.name} — ${t.title}`)));
  const methodBoxes = h("div", { class: "methods", id: "f-methods" }, methods.map((m) =>
    h("label", { class: "method", title: m.description },
      h("input", { type: "checkbox", name: "methods", value: m.name, checked: chosen.has(m.name) }),
      h("span", {}, m.name), m.paper ? null : h("small", { class: "muted" }, " (beyond the paper)"))));
  const optionInputs = Object.fromEntries(OPTION_FIELDS.map((f) => [f.key, numberInput(`options.${f.key}`, "")]));
  const unitOf = () => tasks.find((t) => t.name === taskSelect.value)?.gamma_unit || "";
  const optionLabels = {};
  const advanced = h("details", { class: "advanced" }, h("summary", {}, "Advanced options"),
    h("div", { class: "grid" }, OPTION_FIELDS.map((f) => {
      const node = field(`options.${f.key}`, f.label, optionInputs[f.key]);
      optionLabels[f.key] = node.querySelector("label");
      return node;
    })));
  const rules = catalogue.robustRules || robustRules(null);
  const robust = robustGroup({ prefix: "options.robust", rules, fields: ROBUST_FIELDS, start: robustDefaults(),
    label: "Judge every candidate on K perturbed scenarios" });
  const submit = h("button", { type: "submit", class: "primary" }, "Start");
  const general = h("div", { class: "form-error", role: "alert" });

  function fillDefaults() {
    const task = tasks.find((t) => t.name === taskSelect.value);
    const values = optionDefaults(task, defaults);
    for (const f of OPTION_FIELDS) {
      optionInputs[f.key].value = values[f.key];
      const gammaish = ["delta_gamma", "gamma_target", "compare_gamma"].includes(f.key);
      optionLabels[f.key].textContent = gammaish && unitOf() ? `${f.label} (${unitOf()})` : f.label;
    }
  }
  function selectedMethods() {
    return [...methodBoxes.querySelectorAll("input:checked")].map((i) => i.value);
  }
  function updateSubmit() {
    const n = selectedMethods().length;
    submit.textContent = n > 1 ? `Start experiment (${n} methods)` : "Start job";
  }
  function showErrors(errs) {
    showFieldErrors(form, general, errs);
    if (Object.keys(errs.fields).some((name) => name.startsWith("options.") && name !== "options.robust"
      && !name.startsWith("options.robust."))) advanced.open = true;
  }

  async function onSubmit(e) {
    e.preventDefault();
    const values = { task: taskSelect.value, character: characterSelect.value, methods: selectedMethods(), budget: form.budget.value, seed: form.seed.value,
      options: Object.fromEntries(OPTION_FIELDS.map((f) => [f.key, optionInputs[f.key].value])),
      robust: robust.values() };
    const run = buildRun(values);
    const own = checkRun(run.body, rules);
    showErrors(own);
    if (hasErrors(own)) return;
    submit.disabled = true;
    try {
      const made = run.kind === "job" ? await api.createJob(run.body) : await api.createExperiment(run.body);
      navigate(run.kind === "job" ? jobHref(made.id) : experimentHref(made.id));
    } catch (err) {
      showErrors(err.status === 422 ? fieldErrors(err.detail, FIELDS) : { fields: {}, other: [err.message] });
    } finally {
      submit.disabled = false;
    }
  }

  const form = h("form", { class: "new-run", novalidate: true, onsubmit: onSubmit },
    h("div", { class: "grid" },
      field("task", "Task", taskSelect),
      field("character", "Character", characterSelect),
      field("budget", "Budget (evaluations per method)", numberInput("budget", params.budget || "200")),
      field("seed", "Seed", numberInput("seed", params.seed || "0"))),
    field("methods", "Methods (several make an experiment, one of the paper's figures)", methodBoxes),
    advanced, robust.node, general, h("div", { class: "actions" }, submit));
  taskSelect.addEventListener("change", fillDefaults);
  characterSelect.addEventListener("change", () => { tasks = tasksOf(); fillDefaults(); });
  methodBoxes.addEventListener("change", updateSubmit);
  fillDefaults();
  updateSubmit();
  clear(el).append(h("div", { class: "page-head" }, h("h1", {}, "New run")), form);
  return () => {};
}
