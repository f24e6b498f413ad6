"""At a stored path's last point at or before a gamma, HYBRID's finite-difference probes:
how many fail (GRAD's and HYBRID's descent stops when any does), and the cosine between the
centred gradients with the method's step h and with h/2 over the probes that walk.

    .venv/bin/python scripts/fd_probe_check.py docs/reproduction/paths/push-hybrid-seed0.json 21
"""
import json, sys
import numpy as np
from stepstone.tasks import get_task
from stepstone.evaluation import BatchedEvaluator, Candidate
from stepstone.methods.gradient import FD_STEP
f, target = sys.argv[1], float(sys.argv[2])
d = json.load(open(f)); t = get_task(d['task'], d.get('character', 'planar'))
pts = [p for p in d['points'] if t.advance(p['gamma']) <= t.advance(target) + 1e-12]
p = pts[-1]; theta = np.array([p['theta'][n] for n in t.parameter_names]); g = p['gamma']
ev = BatchedEvaluator(character=t.character)
n = len(theta); out = {}
for scale in (1.0, 0.5):
    h = FD_STEP * scale * t.window()
    cands = [Candidate(g, tuple(t.clip(theta + h * e))) for e in np.eye(n)] + [Candidate(g, tuple(t.clip(theta - h * e))) for e in np.eye(n)]
    r = ev.evaluate(t, cands)
    fails = sum(x.failed for x in r)
    grad = np.array([(r[k].f - r[n + k].f) / (2 * FD_STEP * scale) for k in range(n)])  # per window
    out[scale] = (grad, fails)
a, b = out[1.0][0], out[0.5][0]
ok = np.isfinite(a) & np.isfinite(b)
cos = float(a[ok] @ b[ok] / (np.linalg.norm(a[ok]) * np.linalg.norm(b[ok])))
print(f"{d['task']} {d['method']} at gamma {g:.4g}: failed probes {out[1.0][1]}/{2*n} (h) {out[0.5][1]}/{2*n} (h/2); "
      f"cosine(grad_h, grad_h/2) = {cos:.2f}; |grad| {np.linalg.norm(a[ok]):.3g} vs {np.linalg.norm(b[ok]):.3g}")
