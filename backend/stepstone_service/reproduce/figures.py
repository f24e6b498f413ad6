"""The reproduction's figures, one per task and character, from a summary's rows: a PNG
(matplotlib) and an interactive HTML (plotly), in the paper's style: γ against
cumulative evaluations, and each method's final quality against HYBRID's."""

from __future__ import annotations

import os
from pathlib import Path

from stepstone.tasks import get_task
from stepstone_service.reproduce.common import fmt


def plotly_js(figures_folder: Path) -> Path:
    """One copy of plotly.min.js (from the plotly package) that every character's HTML figures load."""
    js = figures_folder / "plotly.min.js"
    if not js.exists():
        from plotly.offline import get_plotlyjs

        figures_folder.mkdir(parents=True, exist_ok=True)
        js.write_text(get_plotlyjs())
    return js


def figures(task: str, rows: dict, folder: Path, js: Path | None = None) -> tuple[str, str]:
    """The paper-style figure for one run: PNG (matplotlib) and interactive HTML (plotly,
    loading `js`, by default a plotly.min.js beside it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    character = next(iter(rows.values())).get("character", "planar")
    t = get_task(task, character)
    folder.mkdir(parents=True, exist_ok=True)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw={"width_ratios": [3, 1]})
    pfig = make_subplots(rows=1, cols=2, column_widths=[0.75, 0.25],
                         subplot_titles=(f"{task}: γ against evaluations", "final f / HYBRID's"))
    compare = None
    for method, row in sorted(rows.items()):
        ev = [p[0] for p in row["points"]]
        g = [p[1] for p in row["points"]]
        line, = ax.plot(ev, g, label=method, lw=1.6)
        pfig.add_trace(go.Scatter(x=ev, y=g, mode="lines", name=method), row=1, col=1)
        for e, gg, kind in row["points"]:
            if kind == "stochastic fallback":
                ax.plot(e, gg, "o", mfc="none", mec="red", ms=8)
        if method == "GRAD" and row["stop_reason"] == "failed" and ev:
            ax.plot(ev[-1], g[-1], "x", color="red", ms=10, mew=2)
        compare = row["compare_gamma"] if row["compare_gamma"] is not None else compare
    if compare is not None:
        ax.axhline(compare, ls="--", color="grey", lw=1)
    ax.set_xlabel("evaluations")
    ax.set_ylabel(f"γ ({t.gamma_unit})")
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(f"{task}: γ against cumulative evaluations")
    names = [m for m in sorted(rows) if rows[m]["ratio_to_hybrid"] is not None]
    ratios = [rows[m]["ratio_to_hybrid"] for m in names]
    bx.barh(names, ratios, color="tab:blue")
    for k, m in enumerate(names):
        bx.text(ratios[k], k, f" {rows[m]['evaluations']}", va="center", fontsize=8)
    bx.set_title(f"f at γ = {fmt(compare)} / HYBRID's")
    pfig.add_trace(go.Bar(x=ratios, y=names, orientation="h", text=[rows[m]["evaluations"] for m in names],
                          showlegend=False), row=1, col=2)
    fig.tight_layout()
    png = folder / f"{task.lower()}.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    html = folder / f"{task.lower()}.html"
    js = plotly_js(folder) if js is None else js
    pfig.write_html(html, include_plotlyjs=os.path.relpath(js, folder))
    return png.name, html.name
