"""Small analytic continuation problems with known answers, for the method tests."""

import numpy as np

from stepstone.methods import Outcome, Problem


def problem(fn, *, n=2, gamma_target=1.0, delta_gamma=0.1, window=0.1, c0=1.0, theta0=None, lower=-5.0,
            upper=5.0):
    """fn(gamma, theta) -> f, or None where the point fails."""

    def batch_fn(points, step):
        out = []
        for gamma, theta in points:
            f = fn(gamma, theta)
            out.append(Outcome(f=float("nan"), failed=True, terms={}, reason="fell") if f is None
                       else Outcome(f=float(f), failed=False, terms={"g": float(f)}))
        return out

    return Problem(name="ANALYTIC", gamma0=0.0, delta_gamma=delta_gamma, gamma_target=gamma_target,
                   theta0=np.zeros(n) if theta0 is None else np.asarray(theta0, float),
                   lower=np.full(n, lower), upper=np.full(n, upper), window=np.full(n, window), c0=c0,
                   parameter_names=tuple(f"p{i}" for i in range(n)), batch_fn=batch_fn)


def valley(a=(0.0, 0.0), b=(1.0, -0.5)):
    """A straight valley: the best theta at gamma is a + b gamma; nothing fails."""
    a, b = np.asarray(a), np.asarray(b)
    return lambda gamma, theta: float(np.sum((theta - a - b * gamma) ** 2))


def wall(gamma, theta):
    """theta[0] must keep above gamma - 0.3, while the style pulls it to 0."""
    if theta[0] < gamma - 0.3:
        return None
    return float(theta[0] ** 2 + 0.1 * theta[1] ** 2)
