// Form fields shared by the new-run and new-region forms: a labelled input with its hint and
// the box where the API's (or the form's own) message for that field appears.

import { h } from "../dom.js";

export function field(name, label, input, hint = null) {
  return h("div", { class: "field", dataset: { field: name } },
    h("label", { for: `f-${name}` }, label), input,
    hint ? h("small", { class: "hint" }, hint) : null,
    h("div", { class: "field-error", id: `err-${name}`, role: "alert" }));
}

export function numberInput(name, value, step = "any") {
  return h("input", { id: `f-${name}`, name, type: "text", inputmode: "decimal", value, step,
    "aria-describedby": `err-${name}`, autocomplete: "off" });
}

/** Put fieldErrors' {fields, other} next to the fields they name (clearing the last ones). */
export function showFieldErrors(form, general, errs) {
  for (const node of form.querySelectorAll(".field-error")) node.textContent = "";
  for (const node of form.querySelectorAll(".invalid")) node.classList.remove("invalid");
  for (const [name, msgs] of Object.entries(errs.fields)) {
    const box = form.querySelector(`#err-${CSS.escape(name)}`);
    box.textContent = msgs.join("; ");
    box.closest(".field").classList.add("invalid");
  }
  general.textContent = errs.other.join("; ");
}

/**
 * The robust-evaluation group of a form (the server's RobustOptions), off by default: a box that
 * turns it on and one input per ROBUST_FIELDS entry, named `${prefix}.${key}` (a run's
 * `options.robust`, a region's `robust`) so the API's 422s land at them. `values()` gives
 * {on, scenarios, …} as text, what forms.buildRobust reads.
 */
export function robustGroup({ prefix, rules, fields, start, label }) {
  const inputs = Object.fromEntries(fields.map((f) => {
    const name = `${prefix}.${f.key}`;
    const input = f.choices
      ? h("select", { id: `f-${name}`, name, "aria-describedby": `err-${name}` },
        (rules[f.key]?.choices || f.choices).map((c) => h("option", { value: c, selected: c === start[f.key] }, c)))
      : numberInput(name, start[f.key]);
    return [f.key, input];
  }));
  const on = h("input", { type: "checkbox", id: `f-${prefix}`, name: prefix, checked: start.on,
    "aria-describedby": `err-${prefix}` });
  const grid = h("div", { class: "grid robust-fields", id: "robust-fields" },
    fields.map((f) => field(`${prefix}.${f.key}`, f.label, inputs[f.key])));
  const node = h("fieldset", { class: "robust", id: "robust-group" },
    h("legend", {}, "Robust evaluation"),
    h("div", { class: "field", dataset: { field: prefix } },
      h("label", { class: "check" }, on, ` ${label}`),
      h("small", { class: "hint" }, "Each evaluation then costs K + 1 simulations (the plain task must still pass);"
        + " off: one, in the nominal condition."),
      h("div", { class: "field-error", id: `err-${prefix}`, role: "alert" })),
    grid);
  function update() {
    grid.hidden = !on.checked;
    for (const input of Object.values(inputs)) input.disabled = !on.checked;
  }
  on.addEventListener("change", update);
  update();
  return { node, values: () => ({ on: on.checked, ...Object.fromEntries(fields.map((f) => [f.key, inputs[f.key].value])) }) };
}
