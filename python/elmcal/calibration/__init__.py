"""Calibration from real measurements, as a script calls it. The work is done by
the C++ core (``elmcal::calibrate``, ``elmcal::Calibration``, ``elmcal::Compensator``):
registration of the tracker frame, kinematic identification, per-joint harmonic
transmission errors, learned residuals where CV says they help, the calibration
file (format ``elmcal-calibration`` version 2) and compensation. This module
converts units (files and reports: mm, deg) and shapes the reports.

Frames: measured points P live in the tracker (measurement) frame; a calibration
predicts the point in the robot's base frame and its registration T_meas_base maps
it into the tracker frame."""
from __future__ import annotations

import json

import numpy as np

from elmcal import InputError, RobotModel, core

CANDIDATES = tuple(core.calibration_candidates())
Calibration = core.Calibration


def kabsch(A, B):
    """R, t minimising |R A_i + t - B_i| (Kabsch/Umeyama without scale)."""
    T = core.kabsch(np.asarray(A, float), np.asarray(B, float))
    return T[:3, :3], T[:3, 3]


def _T(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def check_inputs(Q, P_mm, what="data"):
    Q, P = np.asarray(Q, float), np.asarray(P_mm, float)
    if Q.ndim != 2 or P.ndim != 2 or len(P) != len(Q) or P.shape[1] < 3 or P.shape[1] % 3:
        raise InputError(f"{what}: joints {Q.shape} and measured points {P.shape} do not match (N x 3, or N x 3K "
                         "for K points of a body)")
    if len(Q) < 12:
        raise InputError(f"{what}: {len(Q)} poses are too few to calibrate (need at least 12)")
    if not (np.isfinite(Q).all() and np.isfinite(P).all()):
        raise InputError(f"{what}: non-finite joints or measured points")
    span = np.ptp(P, axis=0).max()
    if span < 5.0 and np.abs(P).max() < 10.0:
        raise InputError(f"{what}: measured points span only {span:.3g} — they look like metres; "
                         "measurement files are in millimetres")
    return Q, P


def points_base(robot: RobotModel, Q, p_tip_m):
    """The measured point [m] in the base frame for joints Q."""
    T = robot.fk_chain(Q)
    return np.einsum("nij,j->ni", T[:, :3, :3], p_tip_m) + T[:, :3, 3]


def _huber(robust):
    from elmcal.data.plausibility import ROBUST_HUBER_M

    return ROBUST_HUBER_M if robust else 0.0


def register(robot, Q, P_mm, tool_start_mm=(0, 0, 0), robust=False):
    """Tracker -> base transform and measured point on the flange (C++ register_frame)."""
    Q, P = check_inputs(Q, P_mm, "registration")
    return core.register_frame(robot, Q, P / 1000.0, np.asarray(tool_start_mm, float) / 1000.0, _huber(robust))


def identify(robot, Q, P_mm, start, robust=False):
    """Full kinematic identification starting from a registration result."""
    Q, P = check_inputs(Q, P_mm, "identification")
    opts = core.IdentificationOptions(huber_m=_huber(robust))
    return core.identify(robot, Q, P / 1000.0, start.T_meas_base, np.asarray(start.p_tip), opts)


def options(kinds=CANDIDATES, k=5, robust=False, seed=0, tool_start_mm=(0, 0, 0), progress=None, harmonics_grid=None):
    """The C++ CalibrateOptions (its defaults) with the arguments a script gives; `harmonics_grid`
    (e.g. [16]): the harmonic counts K the joint-error CV may choose from (default: the core's grid)."""
    o = core.CalibrateOptions()
    bad = [kd for kd in kinds if kd not in CANDIDATES]
    if bad:
        raise InputError(f"unknown candidate(s) {bad} (known: {', '.join(CANDIDATES)})")
    o.candidates, o.folds, o.seed = list(kinds), int(k), int(seed)
    o.huber_m = _huber(robust)
    o.tool_start_m = np.asarray(tool_start_mm, float) / 1000.0
    if progress is not None:
        o.progress = progress
    if harmonics_grid is not None:
        je = o.joint_errors  # a copy: pybind11 returns the nested struct by value
        je.harmonics_grid = [int(K) for K in harmonics_grid]
        o.joint_errors = je
    return o


def fit_candidate(nominal, Q, P_mm, kind, tool_start_mm=(0, 0, 0), robust=False, seed=0):
    """One candidate fitted on (Q, P [mm]) without the candidates' CV (C++ fit_candidate). Returns a Calibration."""
    Q, P = check_inputs(Q, P_mm)
    return core.fit_candidate(nominal, Q, P / 1000.0, kind, options((kind,), 5, robust, seed, tool_start_mm))


def predict_mm(cal, Q):
    """Predicted measured points [mm] in the calibration's measurement frame."""
    return cal.predict(np.asarray(Q, float)) * 1000.0


def calibrate_mm(nominal, Q, P_mm, tool_start_mm=(0, 0, 0), kinds=CANDIDATES, k=5, robust=False, seed=0, progress=None,
                 holdout_every=0, data_name="", result=False, pose_std_mm=None, measurements_note=""):
    """elmcal::calibrate with the measured points in mm: every candidate scored on random and blocked
    folds, the chosen one fitted on all the (training) data; with holdout_every = N every Nth pose is
    held out and scored. P_mm: N x 3, or N x 3K for K points of a rigid body per pose (point 1 first;
    rigid_body.fit_inputs); pose_std_mm (N): each pose's stated standard deviation (weights).
    Returns (Calibration, its report as a dict: the JSON the core wrote into it),
    with result=True (Calibration, report, the core's CalibrateResult: its kinematic candidate)."""
    Q, P_mm = check_inputs(Q, P_mm)
    o = options(kinds, k, robust, seed, tool_start_mm, progress)
    o.holdout_every, o.data_name, o.measurements_note = int(holdout_every), str(data_name), str(measurements_note)
    if pose_std_mm is not None:
        o.pose_std_m = np.asarray(pose_std_mm, float) / 1000.0
    res = core.calibrate(nominal, Q, P_mm / 1000.0, o)
    return (res.calibration, report_of(res.calibration)) + ((res,) if result else ())


def report_of(cal) -> dict:
    """The report a calibration carries (how it was made), as the core wrote it."""
    return json.loads(cal.report_json)


#: A kinematic parameter's SI unit -> (factor, the unit reports show): m -> mm, rad -> deg, a prismatic
#: joint's scale (ratio) -> ppm.
SHOWN_UNITS = {"m": (1000.0, "mm"), "rad": (180.0 / np.pi, "deg"), "ratio": (1e6, "ppm")}


def parameter_dict(p) -> dict:
    """A kinematic parameter for reports: value and standard error in mm, degrees or ppm (the key says)."""
    f, u = SHOWN_UNITS[p.unit]
    return {"name": p.name, f"value_{u}": p.value * f, f"std_{u}": p.std * f, "identified": p.identified,
            "reason": p.reason}


def report_parameters(cal) -> list:
    """The kinematic parameters of a calibration as reports show them (mm or deg, with standard errors)."""
    return [parameter_dict(p) for p in cal.parameters]


def reregistered(cal, Q, P_mm):
    """The calibration seen from a new tracker set-up, registered on a few poses (Calibration.reregistered:
    where its joint-error term applies it registers the calibration, elsewhere the calibration without it)."""
    return cal.reregistered(np.asarray(Q, float), np.asarray(P_mm, float) / 1000.0)


def registered_nominal_mm(nominal, Q_fit, P_fit, Q_eval, p0_mm):
    """The nominal robot registered on (Q_fit, P_fit), predicting Q_eval [mm]."""
    if len(Q_fit) >= 12:
        reg = register(nominal, Q_fit, P_fit, p0_mm)
        T, p = reg.T_meas_base, np.asarray(reg.p_tip)
    else:  # too few poses to fit the point too: Kabsch with the start point
        p = np.asarray(p0_mm, float) / 1000
        R, t = kabsch(points_base(nominal, Q_fit, p), np.asarray(P_fit) / 1000)
        T = _T(R, t)
    return (points_base(nominal, Q_eval, p) @ T[:3, :3].T + T[:3, 3]) * 1000


# --- services a script (and the CLI) calls ----------------------------------------------

def holdout_mask(n: int, every: int) -> np.ndarray:
    """The poses calibrate holds out: every `every`-th (the last of each group of `every`); 0: none."""
    return (np.arange(n) % every == every - 1) if every > 1 else np.zeros(n, bool)


#: The poses kinematic_cv_score decides on, at most (evenly spaced training poses): the decision costs
#: two kinematic CVs, and on IPA Series A (8,933 training poses) all of them took 36 s of calibrate's 51.
ORIENTATION_DECISION_POSES = 2000


def kinematic_cv_score(robot, Q, fit: dict, k, robust, seed, holdout_every, tool_start_mm) -> float:
    """The kinematic stage's CV score on the training poses of these fit inputs (rigid_body.fit_inputs;
    at most ORIENTATION_DECISION_POSES of them, evenly spaced): the geometric mean of its random- and
    blocked-fold mean errors of point 1 [mm], as calibrate scores its candidates. What decides whether
    a measured orientation enters the fit."""
    train = np.flatnonzero(~holdout_mask(len(Q), holdout_every))
    rows = train[np.unique(np.linspace(0, len(train) - 1, min(len(train), ORIENTATION_DECISION_POSES)).astype(int))]
    std = None if fit["pose_std_mm"] is None else fit["pose_std_mm"][rows]
    _, rep = calibrate_mm(robot, Q[rows], fit["points_mm"][rows], tool_start_mm, ("nominal", "kinematic"), k, robust,
                          seed, pose_std_mm=std)
    s = rep["cv"]["kinematic"]
    return float(np.sqrt(s["mean_mm"] * s["blocked_mean_mm"]) if s.get("blocked_mean_mm") else s["mean_mm"])


def calibrate_data(robot, data: dict, data_path="data", holdout_every=4, tool_start_mm=(0, 0, 0), kinds=CANDIDATES,
                   k=None, robust=False, seed=0, progress=None, force=False, orientation="auto",
                   point_std_mm=None, orientation_std_deg=None):
    """`elmcal calibrate`: a measurement dict screened (elmcal.data.plausibility: joints, distinct poses,
    the nominal registration; gross outliers dropped; force=True takes the data as they are) and
    calibrated, every `holdout_every`-th kept pose held out for the report (0: none). A chosen model
    worse than the nominal robot registered on the data, on the held-out poses, is refused (the data,
    the robot or the tool are off) unless force=True. Returns (Calibration with its report inside, the
    report as a dict with "screening", the poses kept, the kinematic candidate identified alone or None:
    what a URDF can hold). The fit uses every point of the body, the per-pose standard deviations the
    file gives and its measured orientation (rigid_body.fit_inputs; point_std_mm, orientation_std_deg:
    the stated uncertainties where the file has none): with orientation="auto" when it lowers the
    kinematic stage's CV error of point 1 (kinematic_cv_score), "use": always, "ignore": never; the
    report's "orientation" says which."""
    from elmcal.data import measurements as M
    from elmcal.data import plausibility
    from elmcal.data import rigid_body

    M.joints_for(data, robot, data_path, "calibration")
    if holdout_every < 0 or holdout_every == 1:
        raise InputError(f"--holdout-every must be 0 (none) or at least 2, got {holdout_every}")
    kept, notes = plausibility.screen_calibration(robot, data, data_path, tool_start_mm, force)
    Q = kept["joints"]
    k = core.CalibrateOptions().folds if k is None else k
    if orientation not in ("auto", "use", "ignore"):
        raise InputError(f"orientation must be auto, use or ignore, got {orientation!r}")
    fit = rigid_body.fit_inputs(kept, orientation != "ignore", point_std_mm, orientation_std_deg)
    choice, orientation = orientation, None
    if fit["lever_mm"] is not None and choice == "use":
        orientation = {"used": True, "asked": True, "lever_mm": fit["lever_mm"]}
    elif fit["lever_mm"] is not None:  # the orientation is a term like any other: kept where it pays
        without = rigid_body.fit_inputs(kept, False)
        cv = lambda f: kinematic_cv_score(robot, Q, f, k, robust, seed, holdout_every, tool_start_mm)
        with_mm, without_mm = cv(fit), cv(without)
        orientation = {"used": bool(with_mm < 0.995 * without_mm), "kinematic_cv_with_mm": with_mm,
                       "kinematic_cv_without_mm": without_mm, "lever_mm": fit["lever_mm"]}
        if not orientation["used"]:
            fit = dict(without, used=without["used"] + ["not the orientation: the kinematic stage's CV error is no "
                                                        f"lower with it ({with_mm:.4f} against {without_mm:.4f} mm)"])
    cal, rep, res = calibrate_mm(robot, Q, fit["points_mm"], tool_start_mm, kinds, k, robust, seed, progress, holdout_every,
                                 data_path, result=True, pose_std_mm=fit["pose_std_mm"],
                                 measurements_note="; ".join(fit["used"]))
    rep["screening"] = {"poses": int(len(data["joints"])), "kept": int(len(Q)), "notes": notes}
    rep["measurements_used"] = fit["used"]
    if orientation is not None:
        rep["orientation"] = orientation
    held = rep.get("holdout") or {}
    if not force and "nominal" in held and rep["chosen"] in held and held[rep["chosen"]]["mean_mm"] > held["nominal"]["mean_mm"]:
        raise InputError(f"{data_path}: the chosen model '{rep['chosen']}' is worse on the held-out poses than the nominal "
                         f"robot registered on the data ({held[rep['chosen']]['mean_mm']:.4f} against "
                         f"{held['nominal']['mean_mm']:.4f} mm mean): the data, the robot or the tool are off (check "
                         "--robot and the measurement file); --force writes it anyway")
    return cal, rep, kept, res.kinematic
