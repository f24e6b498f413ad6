"""Candidates near theta0: within STOC's window of it, gamma up to three steps from gamma0."""

import numpy as np

from stepstone.evaluation import Candidate


def near_theta0(task, n, seed):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        theta = task.clip(task.theta0() + rng.uniform(-1, 1, len(task.parameters)) * task.window())
        out.append(Candidate(float(task.gamma0 + task.delta_gamma * rng.uniform(0, 3)), tuple(theta)))
    return out
