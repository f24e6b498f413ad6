// The new-region form: a 2-D continuation (POST /api/regions) over a box of a task's γ and one of
// its further axes. The inputs follow the task and axis chosen (regionDefaults); the API's
// validation messages appear next to the fields they name, and nothing is queued on a 422.

import { buildRegion, checkRegion, fieldErrors, hasErrors, REGION_NUMBERS, regionDefaults, regionTasks, ROBUST_FIELDS,
  robustDefaults, robustRules } from "../forms.js";
import { jobHref } from "../router.js";
import { clear, empty, h } from "../dom.js";
import { field, numberInput, robustGroup, showFieldErrors } from "./fields.js";

const FIELDS = ["task", "character", "axis", "axis_range", "strategy", "method", ...REGION_NUMBERS.map((f) => f.key),
  "extend_ribs", "robust", ...ROBUST_FIELDS.map((f) => `robust.${f.key}`)];

export function mountNewRegion(el, { api, catalogue, params, navigate }) {
  const characters = catalogue.characters || [{ name: "planar" }];
  const byCharacter = catalogue.tasksByCharacter || { planar: catalogue.tasks };
  const characterSelect = h("select", { id: "f-character", name: "character" },
    characters.map((c) => h("option", { value: c.name, selected: c.name === (params.character || "planar") },
      c.name === "3d" ? "3D biped" : c.name)));
  const tasksOf = () => regionTasks(byCharacter[characterSelect.value] || catalogue.tasks);
  if (!tasksOf().length) {
    clear(el).append(empty("No task of this server has a further axis to cover.", h("a", { href: "#/new" }, "New run")));
    return () => {};
  }
  const taskSelect = h("select", { id: "f-task", name: "task" });
  const axisSelect = h("select", { id: "f-axis", name: "axis" });
  const strategySelect = h("select", { id: "f-strategy", name: "strategy" },
    [["ribs", "ribs: a spine along γ, then ribs along the axis"], ["lines", "lines: separate paths along γ"]]
      .map(([v, label]) => h("option", { value: v }, label)));
  const methodSelect = h("select", { id: "f-method", name: "method" },
    catalogue.methods.map((m) => h("option", { value: m.name, selected: m.name === "STOC2" }, m.name)));
  const low = numberInput("axis_range.low", "");
  const high = numberInput("axis_range.high", "");
  low.setAttribute("aria-label", "low");
  high.setAttribute("aria-label", "high");
  const numbers = Object.fromEntries(REGION_NUMBERS.map((f) => [f.key, numberInput(f.key, "")]));
  const extend = h("input", { type: "checkbox", id: "f-extend_ribs", name: "extend_ribs" });
  const axisHint = h("small", { class: "hint", id: "axis-hint" });
  const robust = robustGroup({ prefix: "robust", rules: catalogue.robustRules || robustRules(null), fields: ROBUST_FIELDS,
    start: robustDefaults(), label: "Judge every candidate of every sub-run on K perturbed scenarios" });
  const general = h("div", { class: "form-error", role: "alert" });
  const submit = h("button", { type: "submit", class: "primary" }, "Start region");

  const task = () => tasksOf().find((t) => t.name === taskSelect.value);
  const axis = () => task()?.axes.find((a) => a.name === axisSelect.value);
  function fillTasks() {
    const want = params.task || taskSelect.value || "STEPUP";
    clear(taskSelect).append(...tasksOf().map((t) => h("option", { value: t.name, selected: t.name === want },
      `${t.name} — ${t.title}`)));
    fillAxes();
  }
  function fillAxes() {
    clear(axisSelect).append(...task().axes.map((a) => h("option", { value: a.name }, `${a.name} — ${a.title}`)));
    fillDefaults();
  }
  function fillDefaults() {
    const t = task();
    const a = axis();
    const d = regionDefaults(t, a);
    low.value = d.low;
    high.value = d.high;
    for (const f of REGION_NUMBERS) numbers[f.key].value = d[f.key];
    axisHint.textContent = `${a.name} in ${a.unit || "its units"}: value0 ${a.value0}, steps of ${a.delta}, `
      + `bounds [${a.lower}, ${a.upper}]; γ (${t.gamma_name || "γ"}, ${t.gamma_unit}) from ${t.gamma0}.`;
  }

  async function onSubmit(e) {
    e.preventDefault();
    const values = { task: taskSelect.value, character: characterSelect.value, axis: axisSelect.value,
      low: low.value, high: high.value, strategy: strategySelect.value, method: methodSelect.value,
      ...Object.fromEntries(REGION_NUMBERS.map((f) => [f.key, numbers[f.key].value])), extend_ribs: extend.checked,
      robust: robust.values() };
    const { body } = buildRegion(values);
    const own = checkRegion(body, catalogue.robustRules || robustRules(null));
    showFieldErrors(form, general, own);
    if (hasErrors(own)) return;
    submit.disabled = true;
    try {
      const made = await api.createRegion(body);
      navigate(jobHref(made.id));
    } catch (err) {
      showFieldErrors(form, general, err.status === 422 ? fieldErrors(err.detail, FIELDS) : { fields: {}, other: [err.message] });
    } finally {
      submit.disabled = false;
    }
  }

  const form = h("form", { class: "new-run new-region", novalidate: true, onsubmit: onSubmit },
    h("div", { class: "grid" },
      field("task", "Task", taskSelect),
      field("character", "Character", characterSelect),
      field("axis", "Second axis", axisSelect),
      field("axis_range", "The box along the axis (low, high)", h("div", { class: "pair" }, low, high), axisHint),
      field("strategy", "Strategy", strategySelect),
      field("method", "Method", methodSelect),
      ...REGION_NUMBERS.map((f) => field(f.key, f.label, numbers[f.key])),
      field("extend_ribs", "Refinement also continues ribs that ran out of budget short of the box's edge", extend)),
    robust.node, general, h("div", { class: "actions" }, submit));
  characterSelect.addEventListener("change", fillTasks);
  taskSelect.addEventListener("change", fillAxes);
  axisSelect.addEventListener("change", fillDefaults);
  fillTasks();
  clear(el).append(h("div", { class: "page-head" }, h("h1", {}, "New region")),
    h("p", { class: "muted" }, "One skill over a box of two task axes: controllers for every γ and axis value in it, "
      + "and θ(γ, value) blended between them."), form);
  return () => {};
}
