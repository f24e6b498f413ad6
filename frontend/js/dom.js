// A tiny element builder and the shared loading / empty / error blocks.

export function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === null || v === undefined || v === false) continue;
    if (k.startsWith("on") && typeof v === "function") el.addEventListener(k.slice(2), v);
    else if (k === "class") el.className = v;
    else if (k === "dataset") Object.assign(el.dataset, v);
    else if (k in el && typeof v !== "string") el[k] = v;
    else el.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children.flat()) if (c !== null && c !== undefined && c !== false) el.append(c);
  return el;
}

export function clear(el) {
  el.replaceChildren();
  return el;
}

export function loading(text = "Loading…") {
  return h("div", { class: "status loading", role: "status" }, h("span", { class: "spinner" }), text);
}

export function empty(text, ...extra) {
  return h("div", { class: "status empty" }, h("p", {}, text), ...extra);
}

/** An error block; `retry` adds a button. */
export function errorBox(err, retry = null) {
  const unreachable = err && err.status === 0;
  return h("div", { class: "status error", role: "alert" },
    h("strong", {}, unreachable ? "The Stepstone server cannot be reached." : "Something went wrong."),
    h("p", {}, err?.message || String(err)),
    retry ? h("button", { type: "button", onclick: retry }, "Try again") : null);
}

export function bar(fraction, label, cls = "") {
  const pct = Math.round(Math.min(1, Math.max(0, fraction)) * 100);
  return h("div", { class: `progress ${cls}`, title: label, role: "progressbar", "aria-valuemin": "0",
    "aria-valuemax": "100", "aria-valuenow": String(pct), "aria-label": label },
  h("div", { class: "fill", style: `width:${pct}%` }), h("span", { class: "label" }, label));
}

export function stateBadge(state) {
  return h("span", { class: `badge state-${state}`, dataset: { state } }, state);
}
