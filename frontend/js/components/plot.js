// A Plotly chart that is redrawn in place with Plotly.react: layout.uirevision
// keeps the user's zoom and legend choices across live updates.

const CONFIG = { responsive: true, displaylogo: false, modeBarButtonsToRemove: ["lasso2d", "select2d"] };

export function mountPlot(el) {
  let drawn = false;
  return {
    el,
    update(figure) {
      if (!window.Plotly) {
        el.textContent = "Plotting library missing (/vendor/plotly.min.js did not load).";
        return;
      }
      window.Plotly.react(el, figure.data, figure.layout, CONFIG);
      drawn = true;
    },
    destroy() {
      if (drawn && window.Plotly) window.Plotly.purge(el);
    },
  };
}
