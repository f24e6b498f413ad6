"""At a stored path's last point at or before a gamma, HYBRID's finite-difference probes:
how many fail (GRAD's and HYBRID's descent stops when any does), and the cosine between the
centred gradients with the method's step h and with h/2 over the probes that walk.

    .venv/bin/python scripts/fd_probe_check.py docs/reproduction/paths/push-hybrid-seed0.json 21
"""

import json
import sys

import numpy as np

from stepstone.evaluation import BatchedEvaluator, Candidate
from stepstone.methods.gradient import FD_STEP
from stepstone.tasks import get_task


def main(path_file: str, gamma: float) -> None:
    doc = json.load(open(path_file))
    task = get_task(doc["task"], doc.get("character", "planar"))
    point = [p for p in doc["points"] if task.advance(p["gamma"]) <= task.advance(gamma) + 1e-12][-1]
    theta = np.array([point["theta"][n] for n in task.parameter_names])
    evaluator = BatchedEvaluator(character=task.character)
    n = len(theta)
    grads, failed = {}, {}
    for scale in (1.0, 0.5):
        h = FD_STEP * scale * task.window()
        cands = ([Candidate(point["gamma"], tuple(task.clip(theta + h * e))) for e in np.eye(n)]
                 + [Candidate(point["gamma"], tuple(task.clip(theta - h * e))) for e in np.eye(n)])
        res = evaluator.evaluate(task, cands)
        failed[scale] = sum(r.failed for r in res)
        grads[scale] = np.array([(res[k].f - res[n + k].f) / (2 * FD_STEP * scale) for k in range(n)])
    a, b = grads[1.0], grads[0.5]
    ok = np.isfinite(a) & np.isfinite(b)
    cos = float(a[ok] @ b[ok] / (np.linalg.norm(a[ok]) * np.linalg.norm(b[ok]))) if ok.any() else float("nan")
    print(f"{doc['task']} {doc['method']} at gamma {point['gamma']:.4g}: failed probes {failed[1.0]}/{2 * n} (h), "
          f"{failed[0.5]}/{2 * n} (h/2); cosine of the two gradients over the {int(ok.sum())} parameters whose "
          f"probes all walk: {cos:.2f}")


if __name__ == "__main__":
    main(sys.argv[1], float(sys.argv[2]))
