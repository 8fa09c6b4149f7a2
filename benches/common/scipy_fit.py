"""What the fitting benches' Python scripts share (benches/fit_scipy.py, fit_plastic.py): the
table read into the geometry radcal evaluates its models at, and one timed least_squares fit
(method trf, bounds) reported as the benches read it.
"""
import time

import numpy as np
from scipy.optimize import least_squares

# Radiance's threshold (m_brdf.c, normal.c FTINY).
FTINY = 1e-7


def directions(theta, phi):
    """Unit vectors of PAB-Opto angles in degrees (theta from the normal +z)."""
    t, p = np.radians(theta), np.radians(phi)
    return np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1)


def geometry(path):
    """A table `theta_in phi_in theta_out phi_out BSDF` as radcal sees its samples: the
    direction toward the light, the ray from the viewer into the surface, the normal turned
    toward the viewer (as materials that flip see it), the data and the seed's weights
    cos(theta_in)."""
    ti, pi_, to, po, data = np.loadtxt(path).T
    light = directions(ti, pi_)
    view = -directions(to, po)
    normal = np.array([0.0, 0.0, 1.0])
    n = np.where(view @ normal > 0.0, -1.0, 1.0)[:, None] * normal
    return light, view, n, data, np.cos(np.radians(ti))


def fit(residuals, start, lower, upper):
    """least_squares (trf, bounds, its default finite-difference Jacobian) from `start`,
    timed alone: seconds, the cost as radcal reports it (the sum of the squared residuals,
    not least_squares' half of it), the solution and the counts of evaluations."""
    t0 = time.perf_counter()
    r = least_squares(residuals, start, method="trf", bounds=(lower, upper))
    seconds = time.perf_counter() - t0
    return {"seconds": seconds, "cost": float((r.fun ** 2).sum()), "x": r.x.tolist(),
            "nfev": int(r.nfev), "njev": int(r.njev or 0), "points": int(len(r.fun))}
