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
import xml.etree.ElementTree as ET

import numpy as np

from . import InputError, RobotModel, core
from .io import write_text_atomic
from .workflow import error_stats  # one definition: mean / rms / p95 / max of the norms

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
    if Q.ndim != 2 or P.shape != (len(Q), 3):
        raise InputError(f"{what}: joints {Q.shape} and measured points {P.shape} do not match")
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
    return 0.0003 if robust else 0.0  # 0.3 mm: a few times a good tracker's noise


def register(robot, Q, P_mm, p_tip0_mm=(0, 0, 0), robust=False):
    """Tracker -> base transform and measured point on the flange (C++ register_frame)."""
    Q, P = check_inputs(Q, P_mm, "registration")
    return core.register_frame(robot, Q, P / 1000.0, np.asarray(p_tip0_mm, float) / 1000.0, _huber(robust))


def identify(robot, Q, P_mm, start, robust=False):
    """Full kinematic identification starting from a registration result."""
    Q, P = check_inputs(Q, P_mm, "identification")
    opts = core.IdentificationOptions(huber_m=_huber(robust))
    return core.identify(robot, Q, P / 1000.0, start.T_meas_base, np.asarray(start.p_tip), opts)


def options(kinds=CANDIDATES, k=5, robust=False, seed=0, p_tip0_mm=(0, 0, 0), progress=None):
    """The C++ CalibrateOptions (its defaults) with the arguments a script gives."""
    o = core.CalibrateOptions()
    bad = [kd for kd in kinds if kd not in CANDIDATES]
    if bad:
        raise InputError(f"unknown candidate(s) {bad} (known: {', '.join(CANDIDATES)})")
    o.candidates, o.folds, o.seed = list(kinds), int(k), int(seed)
    o.huber_m = _huber(robust)
    o.tool_start_m = np.asarray(p_tip0_mm, float) / 1000.0
    if progress is not None:
        o.progress = progress
    return o


def calibrated_urdf(nominal: RobotModel, ident) -> str:
    """The nominal URDF with the identified joint origin deltas and zero offsets
    (a zero offset is folded into the origin rotation about the joint axis).
    `ident`: an IdentificationResult or a Calibration."""
    root = ET.fromstring(nominal.urdf)
    params = ident.params if hasattr(ident, "params") else ident.parameters
    est = {p.name: p.value for p in params if p.identified}
    for j in root.iter("joint"):
        name = j.get("name")
        d = np.array([est.get(f"{name}.origin_{a}", 0.0) for a in ("x", "y", "z")])
        r = np.array([est.get(f"{name}.origin_r{a}", 0.0) for a in ("x", "y", "z")])
        z = est.get(f"{name}.zero", 0.0)
        if not (d.any() or r.any() or z):
            continue
        o = j.find("origin")
        if o is None:
            o = ET.SubElement(j, "origin")
        xyz = np.array([float(v) for v in o.get("xyz", "0 0 0").split()])
        rpy = np.array([float(v) for v in o.get("rpy", "0 0 0").split()])
        R = core.rpy_to_matrix(*rpy) @ core.rpy_to_matrix(*r)
        if z:
            ax = j.find("axis")
            a = np.array([float(v) for v in ax.get("xyz").split()])
            a = a / np.linalg.norm(a)
            K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
            R = R @ (np.eye(3) + np.sin(z) * K + (1 - np.cos(z)) * K @ K)
        rr = np.array([np.arctan2(R[2, 1], R[2, 2]), -np.arcsin(np.clip(R[2, 0], -1, 1)), np.arctan2(R[1, 0], R[0, 0])])
        o.set("xyz", " ".join(f"{v:.12g}" for v in xyz + d))
        o.set("rpy", " ".join(f"{v:.15g}" for v in rr))
    return ET.tostring(root, encoding="unicode")


def fit_candidate(kind, nominal, Q, P_mm, p_tip0_mm, robust=False, seed=0):
    """One candidate fitted on (Q, P) without the candidates' CV. Returns a Calibration."""
    Q, P = check_inputs(Q, P_mm)
    return core.fit_candidate(nominal, Q, P / 1000.0, kind, options((kind,), 5, robust, seed, p_tip0_mm))


def predict_mm(cal, Q):
    """Predicted measured points [mm] in the calibration's measurement frame."""
    return cal.predict(np.asarray(Q, float)) * 1000.0


def parameter_dict(p) -> dict:
    """An identified parameter for reports: value and standard error in mm or degrees (the key says)."""
    mm = p.unit == "m"
    f, u = (1000.0, "mm") if mm else (180.0 / np.pi, "deg")
    return {"name": p.name, f"value_{u}": p.value * f, f"std_{u}": p.std * f, "identified": p.identified,
            "reason": p.reason}


def report_parameters(cal) -> list:
    """The kinematic parameters of a calibration as reports show them (mm or deg, with standard errors)."""
    return [parameter_dict(p) for p in cal.parameters]


def strongest_correlations(ident, threshold=0.5, at_most=12) -> list:
    """The pairs of identified parameters correlated beyond |r| >= threshold, strongest first: the
    ones the data cannot tell apart well (a calibration engineer's first question)."""
    C = np.asarray(ident.correlation)
    idx = list(ident.identified)
    pairs = [(abs(C[a, b]), a, b) for a in range(len(idx)) for b in range(a + 1, len(idx))
             if np.isfinite(C[a, b]) and abs(C[a, b]) >= threshold]
    pairs.sort(reverse=True)
    return [{"a": ident.params[idx[a]].name, "b": ident.params[idx[b]].name, "r": float(C[a, b])}
            for _, a, b in pairs[:at_most]]


def joint_errors_dict(je) -> dict:
    """A JointErrorFit as reports show it (mm, the CV table over random and blocked folds)."""
    return {"parts": je.parts, "harmonics": je.harmonics, "alpha": je.alpha, "compliance_alpha": je.compliance_alpha,
            "joints": [j + 1 for j in je.joints], "cv_rms_mm": je.cv_rms_m * 1e3, "blocked_rms_mm": je.blocked_rms_m * 1e3,
            "cv_rms_none_mm": je.cv_rms_none_m * 1e3, "blocked_rms_none_mm": je.blocked_rms_none_m * 1e3,
            "reason": je.reason, "time_s": je.time_s,
            "table": [{"parts": r.parts, "harmonics": r.harmonics, "alpha": r.alpha, "compliance_alpha": r.compliance_alpha,
                       "cv_rms_mm": r.cv_rms_m * 1e3, "blocked_rms_mm": r.blocked_rms_m * 1e3, "eligible": r.eligible}
                      for r in je.table]}


def report_dict(rep) -> dict:
    """The C++ CalibrateReport as a JSON-ready dict in mm."""
    names = list(rep.fold_names)
    out = {"cv": {s.kind: {"mean_mm": s.mean_m * 1e3, "rms_mm": s.rms_m * 1e3, "p95_mm": s.p95_m * 1e3,
                           "max_mm": s.max_m * 1e3, "blocked_mean_mm": s.blocked_mean_m * 1e3,
                           "eligible": s.eligible, "base": s.base, "note": s.note, "time_s": s.time_s,
                           "folds_mean_mm": {n: v * 1e3 for n, v in zip(names, s.fold_mean_m)}} for s in rep.cv},
           "chosen": rep.chosen, "reason": rep.reason, "n": rep.n, "k": rep.folds, "time_s": rep.time_s,
           "folds": [{"name": n, "blocked": bool(b)} for n, b in zip(names, rep.fold_blocked)],
           "registration_rms_mm": rep.registration_rms_m * 1e3}
    ident = rep.identification
    if ident is not None:
        out["identification"] = {
            "rank": ident.rank, "observability_index": ident.observability_index,
            "condition_number": ident.condition_number, "rms_start_mm": ident.rms_start_m * 1000,
            "rms_final_mm": ident.rms_final_m * 1000, "outliers": len(ident.outliers), "time_s": ident.time_s,
            "params": [parameter_dict(p) for p in ident.params],
            "correlations": strongest_correlations(ident)}
    if rep.joint_errors is not None:
        out["joint_errors"] = joint_errors_dict(rep.joint_errors)
    out["joint_error_fits"] = {k: joint_errors_dict(f) for k, f in rep.joint_error_fits}
    return out


def calibrate(nominal, Q, P_mm, p_tip0_mm=(0, 0, 0), kinds=CANDIDATES, k=5, robust=False, seed=0, progress=None):
    """Choose among the candidates by k-fold CV (smallest mean error), then fit the
    chosen one on all the data (C++ elmcal::calibrate). Returns (Calibration, report dict)."""
    Q, P_mm = check_inputs(Q, P_mm)
    res = core.calibrate(nominal, Q, P_mm / 1000.0, options(kinds, k, robust, seed, p_tip0_mm, progress))
    return res.calibration, report_dict(res.report)


def reregistered(cal, Q, P_mm):
    """The calibration seen from a new tracker set-up, registered on a few poses (Kabsch)."""
    R, t = kabsch(cal.predict_base(np.asarray(Q, float)), np.asarray(P_mm, float) / 1000.0)
    return cal.with_registration(_T(R, t))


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


def compensate(cal, targets_mm, orientation_deg=None, seed_q=None, options=None):
    """Joint commands for a controller that runs the nominal kinematics, so that the measured point
    lands on the targets [mm] of the calibration's target frame (its cell: the measurement frame, or
    a user frame), by the C++ CompensationStream -- the one place of the rules:
    orientation: the targets' own (ZYZ deg, one for all or one per target); None: with seed joints
    their nominal TCP orientation, else the calibration cell's default;
    seeds [rad]: one per target (NaN rows: none), one joint vector (the first target's), or None; a
    target without one is seeded by the last executable command, and the first by the calibration's
    nearest measured configuration (or the cell's configuration flags).
    Returns commanded TCP positions [mm], joints [deg] (NaN rows where the status carries none),
    iterations, status names, and "executable" per target."""
    from . import comau

    comp = core.Compensator(cal, options or core.CompensatorOptions())
    X = np.atleast_2d(np.asarray(targets_mm, float))
    has_ori = orientation_deg is not None
    O = np.broadcast_to(np.asarray(orientation_deg if has_ori else (0.0, 0.0, 0.0), float), X.shape)
    T = np.stack([comau.pos_to_transform(*x, *o) for x, o in zip(X, O)])
    seeds = None if seed_q is None else np.asarray(seed_q, float)
    if seeds is not None and seeds.ndim == 1:  # the first target's seed; the others carry
        first = seeds
        seeds = np.full((len(X), len(first)), np.nan)
        seeds[0] = first
    if seeds is not None and seeds.shape != (len(X), cal.dof):
        raise InputError(f"seeds: expected ({len(X)}, {cal.dof}) joints, got {seeds.shape}")
    cmd, Q, st, it, _ = comp.compensate(T, [has_ori] * len(X), seeds)
    status = [core.comp_status_name(core.CompStatus(int(s))) for s in st]
    return {"xyz_mm": cmd[:, :3, 3] * 1000.0, "orientation_deg": np.array([comau.transform_to_pos(c)[3:] for c in cmd]),
            "joints_deg": np.degrees(Q), "iterations": it, "status": status,
            "executable": np.array([core.executable(core.CompStatus(int(s))) for s in st], bool)}


# --- services a script (and the CLI) calls ----------------------------------------------

def holdout_mask(n: int, every: int) -> np.ndarray:
    """The poses calibrate holds out: every `every`-th (the last of each group of `every`); 0: none."""
    return (np.arange(n) % every == every - 1) if every > 1 else np.zeros(n, bool)


def calibrate_with_holdout(robot, data: dict, data_path="data", holdout_every=4, p_tip0_mm=(0, 0, 0),
                           kinds=CANDIDATES, k=None, robust=False, seed=0, progress=None):
    """`elmcal calibrate`: hold out every Nth pose (0: none), calibrate on the rest (CV choice),
    and report the held-out error of the chosen model and of the nominal and kinematic ones.
    Returns (Calibration, report dict with cv, chosen, reason, identification, holdout, ...)."""
    from . import measurements as M

    Q = np.radians(M.require(data, "joints_deg", data_path, "calibration"))
    P = M.require(data, "measured_mm", data_path, "calibration")
    if Q.shape[1] != robot.dof:
        raise InputError(f"{data_path}: {Q.shape[1]} joint columns, robot '{robot.name}' has {robot.dof} joints")
    if holdout_every < 0 or holdout_every == 1:
        raise InputError(f"--holdout-every must be 0 (none) or at least 2, got {holdout_every}")
    test = holdout_mask(len(Q), holdout_every)
    tr = ~test
    k = core.CalibrateOptions().folds if k is None else k
    cal, rep = calibrate(robot, Q[tr], P[tr], p_tip0_mm, kinds, k, robust, seed, progress)
    holdout = {}
    if test.any():
        for kd in [kd for kd in kinds if kd in ("nominal", "kinematic")] + [rep["chosen"]]:
            if kd not in holdout:
                c = cal if kd == rep["chosen"] else fit_candidate(kd, robot, Q[tr], P[tr], p_tip0_mm, robust, seed)
                holdout[kd] = error_stats(P[test] - predict_mm(c, Q[test]))
    rep["holdout"], rep["n_holdout"], rep["holdout_every"] = holdout, int(test.sum()), holdout_every
    return cal, rep


def save_with_report(path, cal, report: dict, data_path=None):
    """The calibration file with the report of what made it under "report" (atomic write)."""
    d = json.loads(cal.to_json())
    d["report"] = dict(report)
    if "identification" in report:  # the parameters are in "kinematics" (SI); the summary stays here
        d["report"]["identification"] = {k: v for k, v in report["identification"].items() if k != "params"}
    if data_path is not None:
        d["report"]["data"] = str(data_path)
    write_text_atomic(path, json.dumps(d, indent=1))


def load_for_cell(path, robot=None, uframe=None, cnfg=None, orientation=None):
    """The calibration in `path` with the cell options given (None: the file's). `robot` (a preset
    name or URDF path) is checked against the file's digest; an elmcal-model file of elmcal 0.1
    needs it (default ns12-185, the thesis's frame)."""
    from . import comau, load_robot
    from .io import is_calibration_file

    # the C++ loader does the digest check (calibration files) and the conversion (elmcal-model)
    r = load_robot(robot) if robot is not None else None if is_calibration_file(path) else load_robot("ns12-185")
    cal = core.Compensator.from_model_file(str(path), core.CompensatorOptions(), r,
                                           comau.pos_to_transform(*(uframe or comau.THESIS_UFRAME)),
                                           cnfg if cnfg is not None else "W").calibration
    cell = cal.cell
    if uframe is not None:
        cell.targets_in_measurement_frame = False
        cell.T_base_uframe = comau.pos_to_transform(*uframe)
    if cnfg is not None:
        cell.cnfg = cnfg
    if orientation is not None:
        cell.orientation_zyz_deg = np.asarray(orientation, float)
    return cal.with_cell(cell)


def compensate_data(cal, data: dict, data_path="targets", max_correction_mm=None, policy="skip"):
    """Compensate the targets of a measurement-CSV dict (x_mm.., optional e*_deg orientations and
    j*_deg planned joints as seeds). Returns the compensate() dict plus "status_counts"."""
    from . import measurements as M

    xyz = M.require(data, "xyz_mm", data_path, "compensation")
    d = core.CompensatorOptions()
    opts = core.CompensatorOptions(max_correction_m=d.max_correction_m if max_correction_mm is None
                                   else max_correction_mm / 1000.0, policy=getattr(core.DomainPolicy, policy))
    seeds = np.radians(data["joints_deg"]) if data.get("joints_deg") is not None else None
    if seeds is not None and seeds.shape[1] != cal.dof:
        raise InputError(f"{data_path}: {seeds.shape[1]} joint columns, the calibration's robot has {cal.dof}")
    out = compensate(cal, xyz, data.get("orientation_deg"), seed_q=seeds, options=opts)
    out["status_counts"] = {s: out["status"].count(s) for s in sorted(set(out["status"]))}
    return out
