"""The calibration workflow on top of the core: plan poses, measure them on a
twin (or read a measurement file), fit an error model, evaluate it, compensate
targets, and validate the result the way the industry does (Krypton protocol,
ISO 9283). Positions in files and reports are mm in the user frame."""
from __future__ import annotations


import numpy as np

from . import AnalyticIK, IkStatus, InputError, core
from . import comau
from . import measurements as M
from .elm import ELMRegressor
from .progress import notify

#: Default measurement volume [mm] in the user frame: the thesis's box.
THESIS_BOX = (800.0, 1400.0, -600.0, 399.0, 312.0, 1311.0)
THESIS_ORIENTATION = (0.0, 90.0, 0.0)


def error_stats(E_mm) -> dict:
    """mean / rms / p95 / max of the error norms [mm]."""
    E = np.asarray(E_mm, float)
    d = np.linalg.norm(E, axis=1) if E.ndim == 2 else np.abs(E)
    return {"mean_mm": float(d.mean()), "rms_mm": float(np.sqrt(np.mean(d ** 2))),
            "p95_mm": float(np.percentile(d, 95)), "max_mm": float(d.max())}


def sample_targets(n: int, box_mm=THESIS_BOX, rng=None) -> np.ndarray:
    """n positions [mm] uniform in the box (x0, x1, y0, y1, z0, z1)."""
    rng = rng if rng is not None else np.random.default_rng(0)
    b = np.asarray(box_mm, float)
    if b.shape != (6,) or np.any(b[1::2] <= b[0::2]):
        raise InputError(f"box: expected x0,x1,y0,y1,z0,z1 with each max > min, got {list(b)}")
    return rng.uniform(b[0::2], b[1::2], size=(n, 3))


def pose_matrices(xyz_mm, orientation_deg=THESIS_ORIENTATION) -> np.ndarray:
    """(N, 4, 4) TCP poses [m] from positions [mm] and one ZYZ orientation [deg]."""
    xyz = np.atleast_2d(np.asarray(xyz_mm, float))
    T = np.repeat(comau.pos_to_transform(0, 0, 0, *orientation_deg)[None], len(xyz), axis=0)
    T[:, :3, 3] = xyz / 1000.0
    return T


#: The cell a shipped robot is simulated in when the user gives none: user frame (POS),
#: configuration, TCP orientation (ZYZ deg), measurement volume [mm] in the user frame,
#: twin preset and the joints [deg] that seed a numerical IK.
CELL_DEFAULTS = {
    "ns12-185": {"uframe": comau.THESIS_UFRAME, "cnfg": "W", "orientation": THESIS_ORIENTATION,
                 "box": THESIS_BOX, "twin": "realistic", "home_deg": None},
    "ur10": {"uframe": (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), "cnfg": "", "orientation": (0.0, 180.0, 0.0),
             "box": (-500.0, 500.0, 400.0, 900.0, 100.0, 700.0), "twin": "ur10",
             "home_deg": (90.0, -90.0, 90.0, -90.0, -90.0, 0.0)},
    "wam7": {"uframe": (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), "cnfg": "", "orientation": (0.0, 180.0, 0.0),
             "box": (350.0, 700.0, -350.0, 350.0, 50.0, 500.0), "twin": "wam7",
             "home_deg": (0.0, 45.0, 0.0, 90.0, 0.0, 45.0, 0.0)},
}


def cell_defaults(robot_name: str) -> dict:
    """CELL_DEFAULTS of a shipped robot; for any other robot the identity user frame, a
    downward TCP and no box or twin (the user gives them)."""
    return CELL_DEFAULTS.get(robot_name, {"uframe": (0.0,) * 6, "cnfg": "", "orientation": (0.0, 180.0, 0.0),
                                          "box": None, "twin": None, "home_deg": None})


class Cell:
    """A robot in its cell: model, user frame (where targets and measurements
    live) and the arm configuration used for IK. Arms without a closed-form IK
    (e.g. the UR family, a user's URDF) get KDL's numerical IK, each pose seeded by
    the last solution (from `home_deg` for the first): not real-time, fine for planning."""

    def __init__(self, robot, uframe=comau.THESIS_UFRAME, cnfg="W", orientation_deg=THESIS_ORIENTATION,
                 home_deg=None):
        from . import KinematicsError, NumericIK

        self.robot = robot
        self.uframe = comau.pos_to_transform(*uframe) if uframe is not None else np.eye(4)
        self.cnfg = cnfg
        self.orientation = tuple(orientation_deg)
        try:
            self.ik, self.nik = AnalyticIK(robot), None
        except KinematicsError:
            self.ik, self.nik = None, NumericIK(robot)
        self.home = np.radians(home_deg) if home_deg is not None else np.zeros(robot.dof)
        self.revolute = np.array([robot.joint(i).type != core.JointType.prismatic for i in range(robot.dof)])

    def joints_for(self, xyz_mm, progress=None):
        """Nominal IK of positions [mm] in the user frame -> (Q [rad], reachable mask).
        The numeric IK (robots without a closed form) reports progress every 500 poses."""
        T = self.uframe @ pose_matrices(xyz_mm, self.orientation)
        if self.ik is not None:
            Q, st = self.ik.solve(T, self.cnfg)
            return Q, st == int(IkStatus.ok)
        Q, ok, seed = np.zeros((len(T), self.robot.dof)), np.zeros(len(T), bool), self.home
        for i, Ti in enumerate(T):
            if i % 500 == 0:
                notify(progress, f"IK of {len(T)} poses", 0.9 * i / len(T))
            r = self.nik.solve(Ti, seed)
            if r.status != IkStatus.ok and not np.array_equal(seed, self.home):
                r = self.nik.solve(Ti, self.home)
            if r.status == IkStatus.ok:
                # revolute joints at the turn nearest the home configuration: the same pose gets the
                # same joints whatever the order of the poses (a learned model's domain depends on it)
                q = np.asarray(r.q, float)
                turn = np.round((self.home - q) / (2 * np.pi)) * 2 * np.pi
                q2 = np.where(self.revolute, q + turn, q)
                if self.robot.within_limits(q2):
                    q = q2
                Q[i], ok[i] = q, True
                seed = q
        return Q, ok

    def to_uframe_mm(self, p_world_m):
        p = np.atleast_2d(p_world_m)
        Tinv = np.linalg.inv(self.uframe)
        return (p @ Tinv[:3, :3].T + Tinv[:3, 3]) * 1000.0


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
    return {"xyz_mm": xyz[seen], "joints_deg": np.degrees(Q[seen]), "measured_mm": measured[seen],
            "orientation_deg": np.tile(cell.orientation, (int(seen.sum()), 1)),
            "n_programmed": n, "n_unreachable": int((~ok).sum()), "n_dropped": int((~seen).sum())}


def model_inputs(data: dict, inputs: str, path="data") -> tuple[np.ndarray, list[str]]:
    if inputs == "xyz":
        return M.require(data, "xyz_mm", path, "an XYZ model"), list(M.XYZ)
    if inputs == "joints":
        J = M.require(data, "joints_deg", path, "a joint-space model")
        return J, [f"j{i + 1}_deg" for i in range(J.shape[1])]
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


def fit(data: dict, inputs="xyz", hidden="auto", solver="ridge", seed=0, path="data"):
    """An error model e(inputs) from measurements. Returns (estimator, X, input names)."""
    X, names = model_inputs(data, inputs, path)
    E = errors_mm(data, path)
    if len(X) < 10:
        raise InputError(f"{path}: {len(X)} poses are too few to fit an error model (need at least 10)")
    est = ELMRegressor(n_hidden=hidden, init="standardized", solver=solver, random_state=seed)
    est.fit(X, E)
    return est, X, names


def calibration_cell(cell: Cell):
    """The C++ CalibrationCell of a Cell: targets and measurements in its user frame."""
    c = core.CalibrationCell()
    c.targets_in_measurement_frame = False
    c.T_base_uframe = np.linalg.inv(cell.robot.T_world_base) @ cell.uframe
    c.cnfg = cell.cnfg
    c.orientation_zyz_deg = np.asarray(cell.orientation, float)
    return c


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
    if data.get("joints_deg") is None or data.get("xyz_mm") is None:
        return None
    Q = np.radians(np.asarray(data["joints_deg"], float))
    if Q.shape[1] != cell.robot.dof:
        raise InputError(f"{path}: {Q.shape[1]} joint columns, robot '{cell.robot.name}' has {cell.robot.dof} joints")
    fk = cell.to_uframe_mm(cell.robot.fk(Q)[:, :3, 3])
    d = float(np.linalg.norm(fk - np.asarray(data["xyz_mm"]), axis=1).mean())
    if not d <= FK_MISMATCH_MM:
        raise InputError(f"{path}: the FK of robot '{cell.robot.name}' at the file's joints lies {d:.4g} mm (mean) from "
                         f"the file's nominal points x_mm,y_mm,z_mm (more than {FK_MISMATCH_MM:g} mm): the file is in "
                         "another frame, or of another robot or tool. Give the cell (--uframe, --tool) that makes them "
                         "agree; or, if the measured points are in a tracker's frame, use 'elmcal calibrate DATA "
                         "--robot ROBOT' (it registers the frame); or fit without --robot (an error model relative to "
                         "the file's own nominal points)")
    return d


def compensator(model_path, cell: Cell | None, max_correction_mm=10.0, policy="skip"):
    opts = core.CompensatorOptions(max_correction_m=max_correction_mm / 1000.0,
                                    policy=getattr(core.DomainPolicy, policy))
    if cell is None:
        return core.Compensator.from_model_file(str(model_path), opts)
    return core.Compensator.from_model_file(str(model_path), opts, cell.robot, cell.uframe, cell.cnfg)


def compensate(comp, xyz_mm, orientation_deg=THESIS_ORIENTATION) -> dict:
    """Compensated commands for targets [mm] in the compensator's target frame, in order, as a
    controller runs them (the C++ CompensationStream)."""
    T = pose_matrices(xyz_mm, orientation_deg)
    cmd, Q, st, it, E = comp.compensate(T)
    return {"xyz_mm": cmd[:, :3, 3] * 1000.0, "joints_deg": np.degrees(Q), "status": st, "iterations": it,
            "predicted_error_m": E}


def status_counts(st) -> dict:
    """Status name -> count of the status codes st (names from the C++ core)."""
    u, c = np.unique(np.asarray(st), return_counts=True)
    return {core.comp_status_name(core.CompStatus(int(k))): int(n) for k, n in zip(u, c)}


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
    good = np.isin(out["status"], [int(core.CompStatus.ok), int(core.CompStatus.clamped)])
    Qc = np.where(good[:, None], np.radians(out["joints_deg"]), Q)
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
        Q = np.radians(out["joints_deg"])
    seq = np.tile(Q, (cycles, 1))
    meas = cell.to_uframe_mm(twin.measure(seq)).reshape(cycles, len(P), 3)
    res = []
    for k in range(len(P)):
        m = meas[:, k]
        bar = m.mean(axis=0)
        l = np.linalg.norm(m - bar, axis=1)
        res.append({"pose": f"P{k + 1}", "AP_mm": float(np.linalg.norm(bar - P[k])),
                    "RP_mm": float(l.mean() + 3 * l.std(ddof=1))})
    return {"poses": res, "AP_max_mm": max(r["AP_mm"] for r in res), "RP_max_mm": max(r["RP_mm"] for r in res),
            "cycles": cycles}


def export_pdl(path, name, xyz_mm, joints_deg, orientation_deg, cnfg, uframe):
    """A PDL2 program in the style of the thesis's Appendix A with the compensated
    POS and JNTP arrays; written atomically."""
    from .io import write_text_atomic

    n = len(xyz_mm)
    E = np.broadcast_to(np.asarray(orientation_deg, float), (n, 3))  # one orientation or one per target
    u = ", ".join(f"{v:g}" for v in uframe)
    lines = [f"PROGRAM {name} &PA", "VAR vi_Idx : INTEGER", f"VAR wr_Pos : ARRAY[{n}] OF POSITION",
             f"VAR wr_JointPos : ARRAY[{n}] OF JOINTPOS FOR ARM[1]", "BEGIN", "  -- References",
             "  $TOOL := POS(0, 0, 0, 0, 0, 0, '')", "  $BASE := POS(0, 0, 0, 0, 0, 0, '')",
             f"  $UFRAME := POS({u}, '')", "  -- compensated cartesian targets (elmcal)"]
    for i, (p, e) in enumerate(zip(xyz_mm, E), 1):
        lines.append(f"  wr_Pos[{i}] := POS({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}, {e[0]:g}, {e[1]:g}, {e[2]:g}, '{cnfg}')")
    lines.append("  -- compensated joint targets (elmcal)")
    for i, q in enumerate(joints_deg, 1):
        lines.append(f"  JNT(wr_JointPos[{i}], " + ", ".join(f"{v:.3f}" for v in q) + ")")
    lines += [f"  FOR vi_Idx := 1 TO {n} DO", "    MOVE TO wr_JointPos[vi_Idx]", "    DELAY 500", "  ENDFOR",
              f"END {name}"]
    write_text_atomic(path, "\n".join(lines) + "\n")
