"""Validation on a twin the way the industry does it: the Krypton protocol (identify on the
measured poses, then measure other poses with nominal and compensated commands) and ISO 9283
pose accuracy and repeatability."""
from __future__ import annotations

import numpy as np

from elmcal import InputError
from elmcal.control.cell import THESIS_BOX, Cell, sample_targets
from elmcal.control.compensation import compensate, compensator, status_counts
from elmcal.calibration.error_models import fit, save_fit
from elmcal.progress import notify
from elmcal.twin.simulation import simulate
from elmcal.calibration.stats import error_stats, iso9283_ap_rp


def krypton_validate(cell: Cell, twin, model_path, n_programmed=150, n_validation=50, box_mm=THESIS_BOX,
                     inputs="xyz", dropout=0.25, seed=0, hidden="auto", progress=None) -> dict:
    """The Krypton protocol on a twin: program n_programmed poses, measure (drop-outs
    dropped and counted), identify on the survivors, then on n_validation other poses
    measure before (nominal commands) and after (compensated commands): closed loop."""
    notify(progress, "measuring the identification poses", 0.0)
    ident = simulate(cell, twin, n_programmed, box_mm, seed=seed, dropout=dropout)
    notify(progress, "fitting the error model", 0.3)
    est, X, names = fit(ident, inputs=inputs, hidden=hidden, seed=seed)
    save_fit(model_path, est, X, names, cell)
    rng = np.random.default_rng(seed + 10_000)
    targets = sample_targets(4 * n_validation, box_mm, rng)
    Q, ok = cell.joints_for(targets)
    targets, Q = targets[ok][:n_validation], Q[ok][:n_validation]
    notify(progress, "validation: nominal, then compensated commands", 0.6)
    pre = cell.to_uframe_mm(twin.measure(Q)) - targets
    comp = compensator(model_path, cell)
    out = compensate(comp, targets, cell.orientation)
    good = np.isin(out["status"], ["ok", "clamped"])
    Qc = np.where(good[:, None], out["joints"], Q)
    post = cell.to_uframe_mm(twin.measure(Qc)) - targets
    return {"pre": error_stats(pre), "post": error_stats(post), "n_identification": int(len(X)),
            "n_validation": int(len(targets)), "n_programmed": n_programmed,
            "n_dropped": ident["n_dropped"], "n_unreachable": ident["n_unreachable"],
            "compensation_status": status_counts(out["status"]), "model": str(model_path),
            "hidden": int(est.hidden_), "inputs": inputs,
            "_pre_mm": np.linalg.norm(pre, axis=1), "_post_mm": np.linalg.norm(post, axis=1)}


def iso_cube_poses(box_mm=THESIS_BOX) -> np.ndarray:
    """ISO 9283 P1..P5 [mm]: P1 the centre of the largest cube in the box, P2..P5
    on the diagonal plane at 10 % of the diagonal from its corners."""
    b = np.asarray(box_mm, float)
    c = 0.5 * (b[0::2] + b[1::2])
    a = np.min(b[1::2] - b[0::2])
    h = a / 2
    corners = np.array([[h, h, h], [h, -h, -h], [-h, -h, h], [-h, h, -h]])  # diagonal plane corners
    return np.vstack([c, c + 0.8 * corners])


def iso9283(cell: Cell, twin, comp=None, cycles=30, box_mm=THESIS_BOX) -> dict:
    """Positional accuracy AP and repeatability RP [mm] per ISO 9283 (5 poses,
    `cycles` cycles P1..P5), uncompensated or with a compensator."""
    P = iso_cube_poses(box_mm)
    Q, ok = cell.joints_for(P)
    if not ok.all():
        raise InputError(f"ISO 9283: pose(s) {list(np.where(~ok)[0] + 1)} of the cube are not reachable")
    if comp is not None:
        out = compensate(comp, P, cell.orientation)
        Q = out["joints"]
    seq = np.tile(Q, (cycles, 1))
    meas = cell.to_uframe_mm(twin.measure(seq)).reshape(cycles, len(P), 3)
    res = []
    for k in range(len(P)):
        ap, rp = iso9283_ap_rp(meas[:, k] - P[k])
        res.append({"pose": f"P{k + 1}", "AP_mm": ap, "RP_mm": rp})
    return {"poses": res, "AP_max_mm": max(r["AP_mm"] for r in res), "RP_max_mm": max(r["RP_mm"] for r in res),
            "cycles": cycles}


