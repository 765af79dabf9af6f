"""Measurements that cannot be right, refused (or, for single gross outliers, named and dropped)
before any work: joints in radians labelled degrees, joints beyond the robot's limits, points at the
wrong scale or in no frame the robot has, degenerate sets. Every message names what it found and
what it probably is; `--force` (force=True) takes the data as they are."""
from __future__ import annotations

import numpy as np

from elmcal import core
from elmcal.core import InputError

#: A nominal robot registered on real measurements misses by a few mm at most; beyond this mean it
#: is not this robot, tool or frame.
MAX_REGISTERED_NOMINAL_MM = 50.0
#: Joint values this far beyond a limit are not a robot's [deg; mm for a prismatic joint] (encoders
#: overshoot a little).
LIMIT_TOLERANCE_DEG = 1.0
#: A pose this far from the registered nominal's median miss is a gross outlier [mm].
GROSS_OUTLIER_MM = 10.0
#: The screening's registration is robust (Huber at 0.3 mm: a few times a good tracker's noise), as
#: calibrate --robust's (elmcal.calibration uses this value).
ROBUST_HUBER_M = 0.0003


def check_joints(robot, joints, path, force=False) -> None:
    """Joints [rad, m] that were radians in columns labelled _deg, or beyond the robot's limits:
    refused, the pose and joint named (in the file's units: deg, mm for a prismatic joint)."""
    from elmcal.data import measurements as M

    if force or np.size(joints) == 0:
        return
    units = M.joint_units(robot)
    Q = M.to_file_units(joints, units)
    lo, hi = M.to_file_units(robot.lower_limits, units), M.to_file_units(robot.upper_limits, units)
    rot = np.array([u == "deg" for u in units])
    wide = rot & (np.isfinite(hi - lo) & (hi - lo > 20.0) | ~np.isfinite(hi - lo))
    R = Q[:, rot]
    if len(Q) >= 12 and wide.any() and np.abs(R).max() <= np.pi + 0.01 and np.ptp(R, axis=0).max() > 0.05:
        raise InputError(f"{path}: every joint value lies within +-{np.abs(R).max():.3g}: these look like radians "
                         "in columns labelled _deg (multiply by 57.2958, or convert with --columns j1_deg=q1:rad); "
                         "--force takes them as degrees")
    tol = LIMIT_TOLERANCE_DEG
    bad = (Q < lo - tol) | (Q > hi + tol)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        name, col, u = robot.joint_names[j], robot.joint_columns[j], units[j]
        raise InputError(f"{path}: pose {i + 1}: {col} = {Q[i, j]:.6g} is outside joint {j + 1}'s limits "
                         f"({name}: {lo[j]:.6g} .. {hi[j]:.6g} {u}), like {int(bad.sum())} value(s) in all: another "
                         f"robot, or not {'degrees' if u == 'deg' else 'mm'}? --force takes them as they are")


def check_distinct(values, path, need=12, what="calibration") -> None:
    """A set with fewer than `need` distinct poses (rows of joints [rad, m] or points [mm]) cannot
    determine a registration, let alone more."""
    Q = np.round(np.asarray(values, float), 6)
    n = len(np.unique(Q, axis=0)) if len(Q) else 0
    if n < need:
        raise InputError(f"{path}: {len(Q)} rows but only {n} distinct pose(s): {what} needs at least {need} "
                         "different poses")


def gross_outliers(residual_mm, std_mm=None) -> np.ndarray:
    """Mask of poses whose miss lies beyond the median by max(8 robust sigmas, GROSS_OUTLIER_MM); with
    each pose's stated standard deviation `std_mm`, the misses in units of it (scaled to the median
    pose's, beside what the nominal model leaves, as identify() weighs them): a pose the file says is
    10 times less certain may miss by about 10 times more where its noise, not the model, decides."""
    r = np.asarray(residual_mm, float)
    if std_mm is not None:
        s2 = np.asarray(std_mm, float) ** 2  # per coordinate, as r^2 / 3 is
        med = float(np.median(s2))
        tau2 = max(0.0, float(np.median(r ** 2)) / 3.0 - med)  # the model's part (robust: outliers are sought)
        r = r * np.sqrt((tau2 + med) / (tau2 + s2))
    med = np.median(r)
    sig = 1.4826 * np.median(np.abs(r - med))
    return r > med + max(8.0 * sig, GROSS_OUTLIER_MM)


def screen_registration(robot, Q_rad, P_mm, tool_start_mm, path, force=False, std_mm=None):
    """The nominal robot registered on the poses (robustly; weighted by each pose's stated standard
    deviation `std_mm`, where given): gross outliers (in units of it) named and dropped, then a
    mean miss or a scale that no robot has refused with what it probably is. Returns the mask of the
    poses kept and a list of warnings."""
    Q, P = np.asarray(Q_rad, float), np.asarray(P_mm, float)
    S = None if std_mm is None else np.asarray(std_mm, float)
    keep = np.ones(len(Q), bool)
    warnings = []
    tool_m = np.asarray(tool_start_mm, float) / 1000.0
    register = lambda rows: core.register_frame(robot, Q[rows], P[rows] / 1000.0, tool_m, ROBUST_HUBER_M,
                                                np.zeros(0) if S is None else S[rows] / 1000.0)
    reg = register(keep)
    pred = reg.predict(Q)
    miss = np.linalg.norm(P - pred * 1000.0, axis=1)
    out = gross_outliers(miss, S)
    if out.any() and out.sum() <= max(1, len(Q) // 20):  # a few gross outliers: named and dropped
        rows = np.flatnonzero(out)
        warnings.append(f"{path}: {len(rows)} gross outlier pose(s) dropped (miss {miss[rows].min():.4g} .. "
                        f"{miss[rows].max():.4g} mm, the others' median {np.median(miss[~out]):.3g} mm): pose "
                        + ", ".join(str(i + 1) for i in rows[:20]) + (" ..." if len(rows) > 20 else ""))
        keep = ~out
        reg = register(keep)
        pred = reg.predict(Q[keep])
        miss = np.linalg.norm(P[keep] - pred * 1000.0, axis=1)
    if force:
        return keep, warnings
    mean = float(miss.mean())
    if mean > MAX_REGISTERED_NOMINAL_MM:
        # the spread against the nominal robot's at the start point (a registration on points at the wrong
        # scale moves its measured point metres away, and its prediction spreads with it)
        F = robot.fk_chain(Q[keep])
        a, b = (np.einsum("nij,j->ni", F[:, :3, :3], tool_m) + F[:, :3, 3]) * 1000.0, P[keep]
        scale = float(np.sqrt(((b - b.mean(0)) ** 2).sum() / max(((a - a.mean(0)) ** 2).sum(), 1e-300)))
        if not 0.67 < scale < 1.5:
            hint = (f"the measured points spread {scale:.3g} times as far as the robot's: "
                    + ("metres read as mm, or micrometres? " if scale > 100 or scale < 0.01 else "another robot? ")
                    + "(measurement files are in mm)")
        else:
            hint = "another robot or tool (--robot, --tool-start), joints of other poses, or not degrees?"
        raise InputError(f"{path}: the nominal robot registered on the data misses by {mean:.4g} mm on average "
                         f"(more than {MAX_REGISTERED_NOMINAL_MM:g} mm: no robot is that far off): {hint}; "
                         "--force takes the data as they are")
    return keep, warnings


def screen_calibration(robot, data: dict, path, tool_start_mm=(0.0, 0.0, 0.0), force=False):
    """What calibrate checks before any work: joints in degrees and within the robot's limits, enough
    distinct poses, a nominal registration no robot would miss by more than 50 mm (scale named),
    gross outliers named and dropped. Returns (the measurement dict of the poses kept, notes)."""
    from elmcal.data import measurements as M

    Q = M.joints_for(data, robot, path, "calibration")
    P = M.require(data, "measured_mm", path, "calibration")
    check_joints(robot, Q, path, force)
    check_distinct(Q, path)
    keep, notes = screen_registration(robot, Q, P, tool_start_mm, path, force, data.get("std_mm"))
    return (data if keep.all() else M.select_rows(data, keep)), notes


def screen_errors(E_mm, path, force=False):
    """What fit checks before any work on errors e = measured - commanded [mm]: a mean beyond 50 mm
    is no robot's error (another frame, or metres?); gross outliers named and dropped. Returns
    (mask of the poses kept, notes)."""
    E = np.linalg.norm(np.asarray(E_mm, float), axis=1)
    keep = np.ones(len(E), bool)
    notes = []
    out = gross_outliers(E)
    if out.any() and out.sum() <= max(1, len(E) // 20):
        rows = np.flatnonzero(out)
        notes.append(f"{path}: {len(rows)} gross outlier pose(s) dropped (error {E[rows].min():.4g} .. "
                     f"{E[rows].max():.4g} mm, the others' median {np.median(E[~out]):.3g} mm): pose "
                     + ", ".join(str(i + 1) for i in rows[:20]) + (" ..." if len(rows) > 20 else ""))
        keep = ~out
    if not force and len(E) and E[keep].mean() > MAX_REGISTERED_NOMINAL_MM:
        raise InputError(f"{path}: the errors (measured - commanded) are {E[keep].mean():.4g} mm on average (more "
                         f"than {MAX_REGISTERED_NOMINAL_MM:g} mm: no robot is that far off): the measured points in "
                         "another frame (tracker-frame data need elmcal calibrate), or metres? --force takes them "
                         "as they are")
    return keep, notes
