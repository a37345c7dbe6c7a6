#!/usr/bin/env python3
"""The passive fix as a researcher would write it with SciPy, timed beside ours.

Reads the inputs benches/fix.rs wrote (target/fix_inputs.json: transmitter
positions, signed body-frame bearings, the prior, and our answer), solves each
case with scipy.optimize.least_squares (unknowns x, y, heading; residuals the
wrapped bearing differences; finite-difference Jacobian, as a quick reference
script would have it), checks that SciPy's position equals ours to 1e-6 m,
and times the call with timeit (median of repeats).

Tolerances are tightened to 1e-12 so that both solvers answer to the same
accuracy (ours stops within 1e-10 m); both of SciPy's methods for
unconstrained problems are timed, 'trf' (the default) and 'lm' (MINPACK), and
the faster one is the one compared.

Usage: scipy_fix.py INPUTS_JSON OUTPUT_JSON
"""

import json
import math
import statistics
import sys
import timeit

import numpy as np
import scipy
from scipy.optimize import least_squares

TOLERANCE_M = 1e-6
REPEATS = 7


def wrap(a):
    """Wraps angles to (-pi, pi]."""
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def residuals(v, q, beta):
    x, y, psi = v
    phi = np.arctan2(q[:, 1] - y, q[:, 0] - x)
    return wrap(phi - psi - beta)


def start(q, beta, prior):
    """The prior and the heading that best explains the bearings from it."""
    phi = np.arctan2(q[:, 1] - prior[1], q[:, 0] - prior[0])
    d = phi - beta
    return np.array([prior[0], prior[1], math.atan2(np.sin(d).sum(), np.cos(d).sum())])


def solve(case, method):
    q = np.asarray(case["transmitters_m"], dtype=float)
    beta = np.asarray(case["bearings_rad"], dtype=float)
    x0 = start(q, beta, case["prior_m"])
    return least_squares(
        residuals, x0, args=(q, beta), method=method, ftol=1e-12, xtol=1e-12, gtol=1e-12
    )


def median_seconds(fn):
    timer = timeit.Timer(fn)
    number, _ = timer.autorange()
    return statistics.median(t / number for t in timer.repeat(repeat=REPEATS, number=number))


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    with open(sys.argv[1]) as f:
        cases = json.load(f)["cases"]
    out = []
    ok = True
    for case in cases:
        rust = case["rust_solution"]
        row = {"name": case["name"], "methods": {}}
        for method in ("trf", "lm"):
            sol = solve(case, method)
            diff = math.hypot(sol.x[0] - rust["x_m"], sol.x[1] - rust["y_m"])
            seconds = median_seconds(lambda: solve(case, method))
            print(
                f"{case['name']} {method}: scipy ({sol.x[0]:.9f}, {sol.x[1]:.9f}) m, "
                f"heading {sol.x[2]:.9f} rad, {sol.nfev} evaluations | "
                f"rust ({rust['x_m']:.9f}, {rust['y_m']:.9f}) m, heading {rust['heading_rad']:.9f} | "
                f"|difference| {diff:.2e} m | median {seconds * 1e6:.1f} us"
            )
            if not (sol.success and diff <= TOLERANCE_M):
                print(f"  MISMATCH: SciPy and Rust disagree by {diff:.3e} m (> {TOLERANCE_M} m)")
                ok = False
            row["methods"][method] = {
                "median_s": seconds,
                "x_m": sol.x[0],
                "y_m": sol.x[1],
                "heading_rad": sol.x[2],
                "evaluations": int(sol.nfev),
                "difference_m": diff,
            }
        out.append(row)
    with open(sys.argv[2], "w") as f:
        json.dump(
            {
                "python": sys.version.split()[0],
                "numpy": np.__version__,
                "scipy": scipy.__version__,
                "tolerance_m": TOLERANCE_M,
                "cases": out,
            },
            f,
            indent=2,
        )
    if not ok:
        sys.exit("SciPy's fixes differ from ours")


if __name__ == "__main__":
    main()
