"""Measuring on a twin: plan targets in a cell, command them in order, measure."""
from __future__ import annotations

import numpy as np

from elmcal.data import measurements as M
from elmcal.control.cell import THESIS_BOX, Cell, sample_targets
from elmcal.progress import notify


def simulate(cell: Cell, twin, n: int, box_mm=THESIS_BOX, seed: int = 0, dropout: float = 0.0,
             progress=None) -> dict:
    """Plan n targets, command them to the twin in order, measure. Unreachable
    poses and measurement drop-outs (probability `dropout`) are dropped and counted.
    ``progress(stage, fraction)`` is called per block of poses (see elmcal.progress)."""
    rng = np.random.default_rng(seed)
    xyz = sample_targets(n, box_mm, rng)
    Q, ok = cell.joints_for(xyz, progress)
    xyz, Q = xyz[ok], Q[ok]
    notify(progress, "measuring on the twin", 0.95)
    measured = cell.to_uframe_mm(twin.measure(Q))
    seen = rng.random(len(xyz)) >= dropout
    return {"xyz_mm": xyz[seen], "joints": Q[seen], "joint_units": M.joint_units(cell.robot), "measured_mm": measured[seen],
            "orientation_deg": np.tile(cell.orientation, (int(seen.sum()), 1)),
            "n_programmed": n, "n_unreachable": int((~ok).sum()), "n_dropped": int((~seen).sum())}


