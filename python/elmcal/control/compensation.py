"""Compensation as a script calls it: the C++ Compensator and CompensationStream (one engine, one
set of rules: the orientation rule, the first-seed rule, the seed carry, the statuses) with the
targets in mm and degrees."""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from elmcal import InputError, core
from elmcal.data import measurements as M

if TYPE_CHECKING:
    from elmcal.control.cell import Cell


def compensator(model_path, cell: "Cell | None", max_correction_mm=10.0, policy="skip"):
    opts = core.CompensatorOptions(max_correction_m=max_correction_mm / 1000.0,
                                    policy=getattr(core.DomainPolicy, policy))
    if cell is None:
        return core.Compensator.from_model_file(str(model_path), opts)
    return core.Compensator.from_model_file(str(model_path), opts, cell.robot, cell.uframe, cell.cnfg)


def compensate(model, targets_mm, orientation_deg=None, seed_q=None, options=None):
    """`model`: a Calibration (compensated with `options`) or a Compensator. Joint commands for a
    controller that runs the nominal kinematics, so that the measured point
    lands on the targets [mm] of the calibration's target frame (its cell: the measurement frame, or
    a user frame), by the C++ CompensationStream -- the one place of the rules:
    orientation: the targets' own (ZYZ deg, one for all or one per target); None: with seed joints
    their nominal TCP orientation, else the calibration cell's default;
    seeds [rad]: one per target (NaN rows: none), one joint vector (the first target's), or None; a
    target without one is seeded by the last executable command, and the first by the calibration's
    nearest measured configuration (or the cell's configuration flags).
    Returns commanded TCP positions [mm], "joints" [rad, m] (NaN rows where the status carries none)
    with "joint_units" (the files' units of the calibration robot's joints),
    iterations, status names, the model's predicted error at each command [mm] (for a clamped
    target: the correction it needed), "executable" per target, and "outside": per target the
    calibration's parts that fell back to the stage they build on there ('' where all applied; see
    the core's outside_parts)."""
    from elmcal.control import comau

    comp = model if isinstance(model, core.Compensator) else core.Compensator(model, options or core.CompensatorOptions())
    cal = comp.calibration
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
    cmd, Q, st, it, E, outside = comp.compensate(T, [has_ori] * len(X), seeds)
    status = [core.comp_status_name(core.CompStatus(int(s))) for s in st]
    return {"xyz_mm": cmd[:, :3, 3] * 1000.0, "orientation_deg": np.array([comau.transform_to_pos(c)[3:] for c in cmd]),
            "joints": np.asarray(Q, float), "joint_units": M.joint_units(cal.nominal), "iterations": it,
            "status": status,
            "predicted_error_mm": np.asarray(E) * 1000.0, "outside": list(outside),
            "executable": np.array([core.executable(core.CompStatus(int(s))) for s in st], bool)}


def status_counts(status) -> dict:
    """Status name -> count, for status names or the core's status codes."""
    names = [s if isinstance(s, str) else core.comp_status_name(core.CompStatus(int(s))) for s in status]
    return {s: names.count(s) for s in sorted(set(names))}


def load_for_cell(path, robot=None, uframe=None, cnfg=None, orientation=None):
    """The calibration in `path` with the cell options given (None: the file's). `robot` (a preset
    name or URDF path) is checked against the file's digest; an elmcal-model file of elmcal 0.1
    needs it (default ns12-185, the thesis's frame)."""
    from elmcal.control import comau
    from elmcal import load_robot
    from elmcal.io import is_calibration_file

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

    xyz = M.require(data, "xyz_mm", data_path, "compensation")
    d = core.CompensatorOptions()
    opts = core.CompensatorOptions(max_correction_m=d.max_correction_m if max_correction_mm is None
                                   else max_correction_mm / 1000.0, policy=getattr(core.DomainPolicy, policy))
    seeds = M.joints_for(data, cal.nominal, data_path, "seeding") if data.get("joints") is not None else None
    out = compensate(cal, xyz, data.get("orientation_deg"), seed_q=seeds, options=opts)
    out["status_counts"] = status_counts(out["status"])
    return out
