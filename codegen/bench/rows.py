"""One row of the speed-against-error report, and the error measure every row uses.

Below both the measurement of our backends (measure.py) and the peers' (peers_bench.py),
which build rows alike.
"""
from __future__ import annotations

import math

import numpy as np

from hapgen.codegen.evaluate import DomainError

TINY = 1e-300   # the floor of the reference's magnitude in the relative error


def rel_error(got, expected) -> float:
    """Worst over the outputs of max|y - y_ref| / max(max|y_ref|, 1e-300)."""
    worst = 0.0
    for g, e in zip(got, expected):
        g, e = np.asarray(g, float), np.asarray(e, float)
        worst = max(worst, float(np.abs(g - e).max() / max(float(np.abs(e).max()), TINY)))
    return worst


def worst_error(call, function, pts, refs) -> tuple[float, int]:
    """(worst relative error, points refused by the backend's guards)."""
    worst, refused = 0.0, 0
    for x, y in zip(pts, refs):
        try:
            worst = max(worst, rel_error(call(function, *x), y))
        except DomainError:
            refused += 1
    return (worst if len(pts) > refused else math.nan), refused


def row(model, function, backend, ns=(math.nan,) * 3, err=math.nan, ops=None, n_err=0,
         skipped=0, refused=0, n_timed=0, note=""):
    return {"model": model, "function": function, "backend": backend,
            "ns_median": ns[0], "ns_min": ns[1], "ns_max": ns[2], "n_timed": n_timed,
            "worst_rel_err": err, "err_points": n_err, "skipped_points": skipped,
            "refused_points": refused, "ops": ops, "note": note}
