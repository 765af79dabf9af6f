"""Error models of `elmcal fit`: e = measured - commanded [mm] learned on the commanded position
(or joints) with an ELM, saved as a calibration file -- with the cell's robot, or without one
(relative to the file's own nominal points)."""
from __future__ import annotations

import numpy as np

from elmcal import InputError, core
from elmcal.data import measurements as M
from elmcal.control.cell import Cell, calibration_cell
from elmcal.progress import notify


def model_inputs(data: dict, inputs: str, path="data") -> tuple[np.ndarray, list[str]]:
    if inputs == "xyz":
        return M.require(data, "xyz_mm", path, "an XYZ model"), list(M.XYZ)
    if inputs == "joints":
        J = M.require(data, "joints", path, "a joint-space model")  # the model's inputs in the file's units
        return M.to_file_units(J, data["joint_units"]), M.joint_columns(data["joint_units"])
    raise InputError(f"inputs must be 'xyz' or 'joints', got '{inputs}'")


def errors_mm(data: dict, path="data") -> np.ndarray:
    """e = measured - commanded [mm], both in the user frame: a file whose measured points are in the
    tracker's frame (unregistered) is refused, since its "errors" would be the frame offset."""
    if data.get("measured_frame", "same") != "same":
        raise InputError(f"{path}: the measured points are in the {data['measured_frame']}'s frame "
                         f"('# measured_frame: {data['measured_frame']}', as elmcal convert writes them), not in "
                         "the robot's user frame: an error model of elmcal fit would learn the frame offset. Use "
                         f"'elmcal calibrate {path} --robot ROBOT' (it registers the tracker), and evaluate other "
                         "set-ups with 'elmcal evaluate CALIBRATION.json FILE --reregister N'")
    return M.require(data, "measured_mm", path, "an error model") - M.require(data, "xyz_mm", path, "an error model")


def screen(data: dict, path="data", cell: Cell | None = None, force=False):
    """What fit checks before any work (elmcal.data.plausibility): the errors of a robot (mean below
    50 mm), enough distinct poses, with a robot its joints within the limits; gross outliers
    named and dropped. Returns (the measurement dict of the poses kept, notes)."""
    from elmcal.data import plausibility

    E = errors_mm(data, path)
    if data.get("joints") is not None:
        plausibility.check_distinct(data["joints"], path, need=10, what="an error model")
        if cell is not None:
            plausibility.check_joints(cell.robot, M.joints_for(data, cell.robot, path, "a robot's model"), path, force)
    else:
        plausibility.check_distinct(M.require(data, "xyz_mm", path, "an error model"), path, need=10,
                                    what="an error model")
    keep, notes = plausibility.screen_errors(E, path, force)
    return (data if keep.all() else M.select_rows(data, keep)), notes


def fit(data: dict, inputs="xyz", hidden="auto", solver="ridge", seed=0, path="data", progress=None):
    """An error model e(inputs) from measurements. Returns (estimator, X, input names). Memory: the
    inputs and errors per pose, plus the selection's subset (see ELMRegressor)."""
    X, names = model_inputs(data, inputs, path)
    E = errors_mm(data, path)
    if len(X) < 10:
        raise InputError(f"{path}: {len(X)} poses are too few to fit an error model (need at least 10)")
    from elmcal.calibration.elm import ELMRegressor  # scikit-learn: loaded where an estimator is made

    est = ELMRegressor(n_hidden=hidden, init="standardized", solver=solver, random_state=seed)
    if hidden == "auto":
        n_sel = min(len(X), core.SelectionGrid().max_rows)
        notify(progress, f"hidden size and alpha by leave-one-out on {n_sel:,} of {len(X):,} poses, then the fit "
                         "on all", 0.05)
    else:
        notify(progress, f"fit on {len(X):,} poses", 0.05)
    est.fit(X, E)
    notify(progress, "done", 1.0)
    return est, X, names


def save_fit(path, est, X, names, cell: Cell | None, margin=0.05, distance_factor=2.0):
    """Save an error model as a calibration file (format elmcal-calibration): with a cell, the cell's
    nominal robot with the model as its learned residual, its domain of validity (ranges +
    nearest-sample distance) and the cell (user frame, configuration, orientation); without one
    (no --robot), a robot-free error model relative to the file's nominal points."""
    inputs = core.ResidualInputs.joints if names[0].startswith("j") else core.ResidualInputs.point
    dom = core.Domain.from_samples(X, margin, distance_factor)
    if cell is None:
        cal = core.Calibration.robot_free_error_model(est.elm_, inputs, dom)
    else:
        bare = cell.robot.with_base(np.eye(4)).with_tool(np.eye(4))
        cal = core.Calibration.from_error_model(est.elm_, inputs, dom, bare, calibration_cell(cell),
                                                 cell.robot.T_flange_tcp)
    cal.save(str(path))
    return cal


#: The mean distance [mm] beyond which a robot's FK of a file's joints is not the file's nominal points.
FK_MISMATCH_MM = 1.0


def check_robot_matches(cell: Cell, data: dict, path="data") -> float | None:
    """The mean distance [mm] between the cell robot's FK of the file's joints and the file's nominal
    points (x_mm..); refused beyond FK_MISMATCH_MM: the file is in another frame, or of another robot
    or tool. None when the file has no joints or no nominal points."""
    if data.get("joints") is None or data.get("xyz_mm") is None:
        return None
    Q = M.joints_for(data, cell.robot, path, "the robot check")
    fk = cell.to_uframe_mm(cell.robot.fk(Q)[:, :3, 3])
    d = float(np.linalg.norm(fk - np.asarray(data["xyz_mm"]), axis=1).mean())
    if not d <= FK_MISMATCH_MM:
        raise InputError(f"{path}: the FK of robot '{cell.robot.name}' at the file's joints lies {d:.4g} mm (mean) from "
                         f"the file's nominal points x_mm,y_mm,z_mm (more than {FK_MISMATCH_MM:g} mm): the file is in "
                         "another frame, or of another robot or tool. Give the user frame (--uframe) that makes them "
                         "agree; or, if the measured points are in a tracker's frame or the tool is not the flange, use "
                         "'elmcal calibrate DATA --robot ROBOT' (it registers the frame and finds the measured point); "
                         "or fit without --robot (an error model relative to the file's own nominal points)")
    return d


