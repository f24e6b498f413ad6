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
