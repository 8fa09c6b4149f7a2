"""Radiance's `plastic` in numpy, for `cargo bench --bench fit_plastic`: its BRDF exactly as
normal.c (and radcal's src/material/builtin.rs) computes it for grey data, fitted with scipy's
least_squares (method trf, bounds as radcal's defaults) with the seed's objective (residuals
(data - model) cos θi), free: the grey colour A1, ρs A4 and the roughness A5.

    BRDF = C (1 - ρs) / π + ρs W-G-M-D lobe, where the light is in front (cos θi > 1e-7)
    lobe = exp(-tan²δ / α'²) (h·h) / (π (h·n)⁴ α'²), α'² = α² + ω / 4π, h = l - v,
    tan²δ = (h·h - (h·n)²) / (h·n)², v the ray from the viewer; dropped at or below 1e-7

(the diffuse part is dropped where 1 - ρs ≤ 1e-7, the lobe where α² or ρs is).

Usage: python fit_plastic.py TABLE START_A1 START_A4 START_A5
TABLE: theta_in phi_in theta_out phi_out BRDF per line. Reads the table and computes the
geometry, fits once to warm up and prints its JSON line; then fits again for each line read
on standard input, printing one JSON line each (the time is least_squares' alone), until the
end of the input.
"""
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "common"))
from scipy_fit import FTINY, fit, geometry  # noqa: E402

# The source's solid angle, sr: radcal fit's default --omega.
OMEGA = 1e-5


def main():
    start = np.array([float(x) for x in sys.argv[2:5]])
    light, view, n, data, weight = geometry(sys.argv[1])
    # What the parameters do not change, once: the light's cosine and the half vector's
    # terms of the lobe.
    lit = (light * n).sum(1) > FTINY
    h = light - view
    hn = (h * n).sum(1)
    d2 = hn * hn
    hh = (h * h).sum(1)
    tan2 = (hh - d2) / d2
    pi_d4 = np.pi * d2 * d2

    def model(a):
        colour, rspec, rough = a
        alpha2 = rough * rough
        rho_d = 1.0 - rspec
        value = np.full(len(data), colour * (rho_d / np.pi) if rho_d > FTINY else 0.0)
        if alpha2 > FTINY and rspec > FTINY:
            a2 = alpha2 + OMEGA / (4.0 * np.pi)
            lobe = np.exp(-tan2 / a2) * hh / (pi_d4 * a2)
            value += rspec * np.where(lobe > FTINY, lobe, 0.0)
        return np.where(lit, value, 0.0)

    def residuals(a):
        return (data - model(a)) * weight

    def once():
        print(json.dumps(fit(residuals, start, [0.0, 0.0, 0.001], [1.0, 1.0, 1.0])), flush=True)

    once()
    for _ in sys.stdin:
        once()


main()
