"""Evaluation: the error of a measurement set before and after a calibration or an error model,
per pose (what reports plot) and as statistics (what `elmcal evaluate` prints).

Three kinds of model, one entry point (errors_of):
- a calibration of `calibrate` (tracker frame): before is the nominal robot registered on the data;
  after the calibration, optionally re-registered on N poses of another set-up;
- an error model of `fit --robot` (user frame): before is |measured - commanded| as the file has it;
  after |measured - predicted|, the prediction through the robot's joints;
- an error model of `fit` without a robot: before and after both from the file's own nominal points
  (x_mm..): |measured - nominal| and |measured - nominal - e_hat(inputs)|.

Every evaluation names what "before" is and, where the file allows, also gives the raw error as
measured (measured - nominal columns, same frame) and the nominal robot re-registered on the data.
An after-error worse than twice the before-error plus 1 mm is refused: the model does not belong
to the data (another set-up, frame, robot or tool), and publishing it would mislead."""
from __future__ import annotations

import numpy as np

from elmcal import calibration as C
from elmcal import core
from elmcal.data import measurements as M
from elmcal.core import InputError
from elmcal.calibration.stats import error_stats

#: An after-error beyond IMPLAUSIBLE_FACTOR x before + IMPLAUSIBLE_OFFSET_MM is no figure but a model
#: that does not belong to the data.
IMPLAUSIBLE_FACTOR = 2.0
IMPLAUSIBLE_OFFSET_MM = 1.0


def check_plausible(before: dict, after: dict, path, hint: str) -> None:
    """Refuse an evaluation whose mean after-error exceeds 2 x the before-error + 1 mm."""
    b, a = before["mean_mm"], after["mean_mm"]
    if not (np.isfinite(a) and np.isfinite(b)):
        raise InputError(f"{path}: non-finite errors (values in the file out of any physical range?)")
    if a > IMPLAUSIBLE_FACTOR * b + IMPLAUSIBLE_OFFSET_MM:
        raise InputError(f"{path}: the mean error after the model ({a:.4g} mm) exceeds {IMPLAUSIBLE_FACTOR:g} x the "
                         f"error before it ({b:.4g} mm) + {IMPLAUSIBLE_OFFSET_MM:g} mm: the model does not belong to "
                         f"this data. {hint}")


def raw_errors_mm(data: dict):
    """measured - nominal as the file has them (x_mm.. and mx_mm.. in the same frame), else None."""
    if data.get("measured_frame", "same") != "same" or data.get("xyz_mm") is None or data.get("measured_mm") is None:
        return None
    return np.asarray(data["measured_mm"]) - np.asarray(data["xyz_mm"])


def _joints(cal, data, data_path):
    return M.joints_for(data, cal.nominal, data_path, "evaluation")


def _tracker_frame(cal, data: dict, data_path, reregister) -> dict:
    """A calibration of `calibrate`: before the nominal registered on the data (or on the N poses of
    a re-registration), after the calibration (re-registered on the same N poses)."""
    Q = _joints(cal, data, data_path)
    P = M.require(data, "measured_mm", data_path, "evaluation")
    nominal, p0 = cal.nominal, cal.T_tip_tool[:3, 3] * 1000.0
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
    return {"before_mm": before, "after_mm": P[ev] - C.predict_mm(cal, Q[ev]), "evaluated": ev, "Q": Q[ev],
            **body_errors(cal, data, Q, ev, None if not reregister else ~ev),
            "calibration": cal, "reregistered_on": int(len(Q) - ev.sum()), "frame": "tracker",
            "before_is": "the nominal robot registered on the data" + (" (on the re-registration poses)" if reregister else ""),
            "hint": "The file was probably measured in another tracker set-up: register anew with --reregister N "
                    "(N >= 3 poses spread over the file, e.g. 31)" if not reregister else
                    "Was it made for another robot or tool?"}


def body_errors(cal, data: dict, Q, ev, fit=None) -> dict:
    """Beyond point 1, where the file and the calibration both have them: 'points_after_mm' (per
    point 2..K of the body, its error vectors on the evaluated poses) and 'orientation_after_deg' (per
    evaluated pose, the angle between the measured orientation and the calibration's). Both through
    the calibrated chain and the registration: the joint errors and a learned residual are point 1's.
    `fit` (a mask of the re-registration poses): the body's orientation on the tool is registered
    anew there, as the frame is (another set-up may mount the probe otherwise)."""
    from elmcal.data import rigid_body

    out = {}
    F = cal.chain.fk_chain(Q[ev])
    T = np.asarray(cal.T_meas_base)
    others = np.asarray(cal.other_points, float).reshape(-1, 3)
    R_tool = rigid_body.tool_rotation(np.asarray(cal.T_tip_tool)[:3, 3], others)
    markers = others[:len(others) - 3] if R_tool is not None else others  # an orientation's three are last
    more = data.get("other_points_mm")
    if more is not None and more.shape[1] <= len(markers):
        out["points_after_mm"] = [
            more[ev, k] - ((np.einsum("nij,j->ni", F[:, :3, :3], markers[k]) + F[:, :3, 3]) @ T[:3, :3].T + T[:3, 3]) * 1000.0
            for k in range(more.shape[1])]
    R_all = rigid_body.measured_rotations(data)
    if R_all is not None:
        if fit is not None or R_tool is None:  # registered on the re-registration poses, else on the evaluated ones
            on = fit if fit is not None else ev
            R_tool = rigid_body.mean_rotation(np.swapaxes(T[:3, :3] @ cal.chain.fk_chain(Q[on])[:, :3, :3], 1, 2) @ R_all[on])
            out["orientation_registered_on"] = "the re-registration poses" if fit is not None else \
                "the evaluated poses (the calibration has no orientation)"
        out["orientation_after_deg"] = rigid_body.angle_deg(T[:3, :3] @ F[:, :3, :3] @ R_tool, R_all[ev])
    return out


def _user_frame(cal, data: dict, data_path) -> dict:
    """An error model of `fit`: before |measured - commanded|, after |measured - predicted|."""
    from elmcal.calibration import error_models

    E = error_models.errors_mm(data, data_path)
    everything = np.ones(len(E), bool)
    P = M.require(data, "measured_mm", data_path, "evaluation")
    hint = "Was it made for another robot, tool or user frame?"
    if cal.robot_free:  # relative to the file's own nominal points
        inputs = "xyz" if cal.residual_inputs == core.ResidualInputs.point else "joints"
        X, _ = error_models.model_inputs(data, inputs, data_path)
        if X.shape[1] != (3 if inputs == "xyz" else cal.dof):
            raise InputError(f"{data_path}: the error model takes {cal.dof} joints, the file has {X.shape[1]}")
        e_hat, inside = cal.predict_error(X)
        return {"before_mm": E, "after_mm": E - np.asarray(e_hat) * 1000.0, "evaluated": everything, "Q": None,
                "in_domain": np.asarray(inside, bool), "calibration": cal, "frame": "file",
                "before_is": "as measured: measured - the file's nominal points", "hint": hint}
    if data.get("joints") is not None:
        Q = _joints(cal, data, data_path)
    else:  # the commanded poses through the nominal IK of the calibration's cell
        c = cal.cell
        from elmcal.control import comau

        from elmcal.control.cell import Cell

        the_cell = Cell(cal.nominal.with_tool(cal.T_tip_tool), comau.transform_to_pos(c.T_base_uframe), c.cnfg,
                      tuple(c.orientation_zyz_deg))
        Q, ok = the_cell.joints_for(M.require(data, "xyz_mm", data_path, "evaluation"))
        if not ok.all():
            raise InputError(f"{data_path}: {int((~ok).sum())} commanded pose(s) unreachable for the nominal robot")
    return {"before_mm": E, "after_mm": P - cal.predict(Q) * 1000.0, "evaluated": everything, "Q": Q,
            "calibration": cal, "frame": "user", "before_is": "as measured: measured - commanded", "hint": hint}


def _legacy_model(model_path, data: dict, data_path) -> dict:
    """An elmcal-model file of elmcal 0.1 (an ELM on commanded xyz or joints)."""
    from elmcal.calibration import error_models

    E = error_models.errors_mm(data, data_path)
    elm, meta = core.load_model(str(model_path))
    inputs = "joints" if meta.inputs[0].startswith("j") else "xyz"
    X, names = error_models.model_inputs(data, inputs, data_path)
    if names != list(meta.inputs):
        raise InputError(f"{data_path}: the model takes {list(meta.inputs)}, the file has {names}")
    everything = np.ones(len(E), bool)
    return {"before_mm": E, "after_mm": E - elm.predict(X), "evaluated": everything, "Q": None,
            "in_domain": everything, "calibration": None, "frame": "user",
            "before_is": "as measured: measured - commanded", "hint": "Was it made for another robot or user frame?"}


def coverage(cal, Q) -> dict:
    """Where the parts of a calibration apply on poses Q [rad]: the fraction of poses with every joint
    series inside its coverage, per joint with a series, and inside the learned residual's domain."""
    series, uncovered, residual = cal.coverage(Q)
    names = cal.nominal.joint_names
    per = {names[j]: float(np.mean((np.asarray(uncovered) >> j) & 1 == 0))
           for j, h in enumerate(cal.joint_errors.joints) if h.harmonics >= 0}
    out = {"series_covered_fraction": float(np.mean(series)) if len(series) else 1.0, "joints": per}
    if cal.has_residual:
        out["residual_in_domain_fraction"] = float(np.mean(residual)) if len(residual) else 1.0
    return out


def load_model(path):
    """A calibration file as a Calibration; None for an elmcal-model file of elmcal 0.1 (the one
    format detector is the core's)."""
    from elmcal.io import read_bytes

    fmt = core.detect_format(read_bytes(path, "calibration file"))
    if fmt == "elmcal-model":
        return None
    return core.Calibration.load(str(path))


def errors_of(model, data: dict, data_path="data", reregister=0, check=True, force=False) -> dict:
    """Per-pose error vectors before and after any calibration or error model (what reports plot):
    before_mm, after_mm (n x 3, the evaluated poses), evaluated (mask over the file), in_domain (per
    evaluated pose: every part of the model applies), frame ("tracker", "user" or "file"),
    before_is (what before means), as_measured_mm and nominal_registered_mm where the file allows,
    coverage, calibration. Refused (InputError) when the after-error is implausible. `model`: a
    Calibration, or the path of a calibration file or of an elmcal-model file."""
    cal = model if isinstance(model, core.Calibration) else load_model(model)
    model_path = model if not isinstance(model, core.Calibration) else "the calibration"
    _screen(cal, data, data_path, reregister, force)
    if cal is None:
        if reregister:
            raise InputError(f"--reregister applies to calibrations made by elmcal calibrate; {model_path} is an "
                             "error model of elmcal fit (user frame)")
        r = _legacy_model(model_path, data, data_path)
    else:
        if cal.robot_free or not cal.cell.targets_in_measurement_frame:
            if reregister:
                raise InputError("--reregister applies to calibrations made by elmcal calibrate (tracker frame); "
                                 f"{model_path} is an error model of elmcal fit (user frame)")
            r = _user_frame(cal, data, data_path)
        else:
            r = _tracker_frame(cal, data, data_path, reregister)
    cal, Q = r["calibration"], r["Q"]
    if cal is not None and not cal.robot_free and Q is not None:
        r["in_domain"] = np.asarray(cal.in_domain(Q), bool)
        r["coverage"] = coverage(cal, Q)
    raw = raw_errors_mm(data)
    if raw is not None:
        r["as_measured_mm"] = raw[r["evaluated"]]
    if cal is not None and not cal.robot_free and data.get("joints") is not None and \
            data.get("measured_mm") is not None and len(data["measured_mm"]) >= 12:
        Qa, P = _joints(cal, data, data_path), np.asarray(data["measured_mm"])
        ev = r["evaluated"]
        r["nominal_registered_mm"] = P[ev] - C.registered_nominal_mm(cal.nominal, Qa, P, Qa[ev], cal.T_tip_tool[:3, 3] * 1000)
    if check:
        check_plausible(error_stats(r["before_mm"]), error_stats(r["after_mm"]), data_path, r["hint"])
    return r


def _screen(cal, data, data_path, reregister, force) -> None:
    """elmcal.data.plausibility before an evaluation: the joints within the calibration robot's limits,
    enough distinct poses (12 to re-register on, else 3)."""
    from elmcal.data import plausibility

    key = "joints" if data.get("joints") is not None else "xyz_mm"
    if data.get(key) is None:
        return
    plausibility.check_distinct(data[key], data_path, need=12 if reregister else 3, what="an evaluation")
    if cal is not None and not cal.robot_free and key == "joints" and data[key].shape[1] == cal.dof:
        plausibility.check_joints(cal.nominal, data[key], data_path, force)


def evaluate_any(model_path, data: dict, data_path="data", reregister=0, force=False) -> dict:
    """`elmcal evaluate`: the statistics of errors_of, named: before (and what it is), after, the
    raw error as measured and the nominal robot re-registered on the data where the file allows,
    and where the calibration's parts apply."""
    r = errors_of(model_path, data, data_path, reregister, force=force)
    cal = r["calibration"]
    out = {"n": int(r["evaluated"].sum()), "before": error_stats(r["before_mm"]), "before_is": r["before_is"],
           "after": error_stats(r["after_mm"]), "frame": r["frame"]}
    if "as_measured_mm" in r:
        out["as_measured"] = error_stats(r["as_measured_mm"])
    if "nominal_registered_mm" in r:
        out["nominal_registered"] = error_stats(r["nominal_registered_mm"])
    if cal is not None:
        out["kind"] = cal.kind
        out["robot"] = None if cal.robot_free else cal.nominal.name
    if "in_domain" in r:
        out["in_domain_fraction"] = float(np.mean(r["in_domain"])) if len(r["in_domain"]) else 1.0
    if "coverage" in r:
        out["coverage"] = r["coverage"]
    if reregister:
        out["reregistered_on"] = r["reregistered_on"]
    out.update(body_stats(r))
    return out


def body_stats(r: dict) -> dict:
    """The statistics of errors_of's errors beyond point 1: 'points' (per other point of the body, its
    number and error statistics [mm]) and 'orientation' (the angle's [deg], and where the probe's
    orientation on the tool came from), each where there are such errors."""
    out = {}
    if "points_after_mm" in r:
        out["points"] = [{"point": k + 2, **error_stats(e)} for k, e in enumerate(r["points_after_mm"])]
    if "orientation_after_deg" in r:
        d = r["orientation_after_deg"]
        out["orientation"] = {"mean_deg": float(d.mean()), "rms_deg": float(np.sqrt(np.mean(d ** 2))),
                              "p95_deg": float(np.percentile(d, 95)), "max_deg": float(d.max()),
                              "tool_orientation_from": r.get("orientation_registered_on", "the calibration")}
    return out
