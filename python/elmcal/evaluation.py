"""Evaluation: the error of a measurement set before and after a calibration or an error model,
per pose (what reports plot) and as statistics (what `elmcal evaluate` prints).

Two frames: a calibration of `calibrate` lives in the tracker frame (before: the nominal robot
registered on the data; after: the calibration, optionally re-registered on N poses of another
set-up); an error model of `fit` lives in the user frame (before: |e| = |measured - commanded|;
after: |measured - predicted|). An after-error orders of magnitude above the before-error is
refused: the calibration does not belong to the data."""
from __future__ import annotations

import numpy as np

from . import calibration as C
from . import core
from .core import InputError
from .workflow import check_plausible, error_stats


def errors_tracker_frame(path, data: dict, data_path="data", reregister=0) -> dict:
    """Per-pose error vectors [mm] of a calibration of `calibrate` on a measurement file (tracker
    frame). before: the nominal robot registered on the data; after: the calibration. With
    reregister = N, both are registered anew on N poses spread evenly over the file (a new tracker
    set-up) and evaluated on the others; otherwise the calibration keeps its own registration and
    the nominal is registered on all. Returns before_mm, after_mm (n x 3, the evaluated poses),
    evaluated (mask over the file), in_domain (per evaluated pose), calibration (as used)."""
    from . import measurements as M

    cal = core.Calibration.load(str(path))
    Q = np.radians(M.require(data, "joints_deg", data_path, "evaluation"))
    P = M.require(data, "measured_mm", data_path, "evaluation")
    if Q.shape[1] != cal.dof:
        raise InputError(f"{data_path}: {Q.shape[1]} joint columns, the calibration's robot has {cal.dof}")
    nominal = cal.nominal
    p0 = cal.T_tip_tool[:3, 3] * 1000.0
    ev = np.ones(len(Q), bool)
    if reregister:
        if not 3 <= reregister <= len(Q) - 3:
            raise InputError(f"--reregister {reregister}: need at least 3 poses and some left to evaluate "
                             f"(the file has {len(Q)})")
        fit = np.unique(np.linspace(0, len(Q) - 1, reregister).astype(int))
        ev[fit] = False
        cal = C.reregistered(cal, Q[fit], P[fit])
        before = P[ev] - C.registered_nominal_mm(nominal, Q[fit], P[fit], Q[ev], p0)
    else:
        before = P - C.registered_nominal_mm(nominal, Q, P, Q, p0)
    return {"before_mm": before, "after_mm": P[ev] - C.predict_mm(cal, Q[ev]), "evaluated": ev,
            "in_domain": np.asarray(cal.in_domain(Q[ev]), bool), "calibration": cal,
            "reregistered_on": int(len(Q) - ev.sum())}


def evaluate_file(path, data: dict, data_path="data", reregister=0) -> dict:
    """The statistics of errors_tracker_frame; an after-error orders of magnitude above the
    before-error is refused (the calibration does not belong to the data)."""
    r = errors_tracker_frame(path, data, data_path, reregister)
    cal = r["calibration"]
    out = {"n": int(r["evaluated"].sum()), "before": error_stats(r["before_mm"]), "after": error_stats(r["after_mm"]),
           "kind": cal.kind, "in_domain_fraction": float(r["in_domain"].mean()), "robot": cal.nominal.name}
    check_plausible(out["before"], out["after"], data_path,
                    "The file was probably measured in another tracker set-up: register anew with --reregister N "
                    "(N >= 3 poses spread over the file, e.g. 31)" if not reregister else
                    "Was it made for another robot or tool?")
    if reregister:
        out["reregistered_on"] = r["reregistered_on"]
    return out


def errors_of(model_path, data: dict, data_path="data", reregister=0) -> dict:
    """Per-pose error vectors before and after any calibration or error model (what reports plot):
    before_mm, after_mm (n x 3), evaluated (mask over the file), in_domain, frame ("tracker" or
    "user"). See errors_tracker_frame and workflow.errors_user_frame."""
    from . import workflow as W
    from .io import is_calibration_file

    if is_calibration_file(model_path) and core.Calibration.load(str(model_path)).cell.targets_in_measurement_frame:
        return dict(errors_tracker_frame(model_path, data, data_path, reregister), frame="tracker")
    if reregister:
        raise InputError("--reregister applies to calibrations made by elmcal calibrate (tracker frame); "
                         f"{model_path} is an error model of elmcal fit (user frame)")
    return dict(W.errors_user_frame(model_path, data, data_path), frame="user")


def evaluate_any(model_path, data: dict, data_path="data", reregister=0) -> dict:
    """`elmcal evaluate`: a calibration of `calibrate` (tracker frame: the nominal registered on the
    data before, the calibration after, optionally re-registered on N poses) or an error model of
    `fit` (user frame: |e| before, |measured - predicted| after)."""
    from . import workflow as W
    from .io import is_calibration_file

    if is_calibration_file(model_path) and core.Calibration.load(str(model_path)).cell.targets_in_measurement_frame:
        return evaluate_file(model_path, data, data_path, reregister)
    if reregister:
        raise InputError("--reregister applies to calibrations made by elmcal calibrate (tracker frame); "
                         f"{model_path} is an error model of elmcal fit (user frame)")
    return W.evaluate(model_path, data, data_path)
