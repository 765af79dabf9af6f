"""Error statistics: one definition of mean / RMS / p95 / max of error norms [mm], for every report."""
from __future__ import annotations

import numpy as np


def error_stats(E_mm) -> dict:
    """mean / rms / p95 / max of the error norms [mm]."""
    E = np.asarray(E_mm, float)
    d = np.linalg.norm(E, axis=1) if E.ndim == 2 else np.abs(E)
    return {"mean_mm": float(d.mean()), "rms_mm": float(np.sqrt(np.mean(d ** 2))),
            "p95_mm": float(np.percentile(d, 95)), "max_mm": float(d.max())}




def iso9283_ap_rp(errors_mm) -> tuple[float, float]:
    """ISO 9283 positional accuracy AP = |mean error| and repeatability RP = mean(l) + 3 s(l) [mm],
    l the distances of the attained points from their barycentre, for the repeated visits of one
    pose (`errors_mm`: attained minus commanded, n x 3, n >= 2)."""
    E = np.asarray(errors_mm, float)
    bar = E.mean(axis=0)
    l = np.linalg.norm(E - bar, axis=1)
    return float(np.linalg.norm(bar)), float(l.mean() + 3 * l.std(ddof=1))
