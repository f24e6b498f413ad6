"""`stepstone reproduce`: every method on every task, through the service's own storage
and runner, then REPRODUCTION.md beside the paper's results.

* `run`: plan the experiments, run them in a SQLite database under the output folder with
  an in-process `Runner` (the same code `stepstone serve` runs), export the paths as JSON
  and summarise them into each character's summary.json;
* `report`: REPRODUCTION.md from the stored summaries and path files only (it runs
  nothing), so every number in it can be checked against them;
* `figures`: the matplotlib and plotly figures the report links;
* `videos` (`--videos-only`, or `--videos` after the runs): each task's best stored
  controller rendered by MuJoCo, the montage and its still, and videos.json, which the
  report reads to link them;
* `robustness` (`--robustness-only`, or `--robustness` after the runs): every stored
  path's final controller and its interpolated controllers under the perturbation family,
  and robustness.json, which the report reads to show survival per kind;
* `paper`: what the paper reports; `common`: the folder layout and the summaries' I/O.

The package imports none of them itself, so the API process (which reads the folder layout
from `common` to load the examples) does not load matplotlib.
"""
