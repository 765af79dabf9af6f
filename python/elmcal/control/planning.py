"""Measurement planning: which poses to measure, and what accuracy they promise.

The choice itself is the C++ core's ``plan_poses`` (I-optimal on the identification Jacobian,
joint-range coverage for the joint-error series, an order for short travel). This module makes
the candidate pool (a file of joint configurations, or configurations sampled within the joint
limits and the measurement volume), keeps the poses a tracker can see, and writes the plan."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from elmcal import AnalyticIK, InputError, KinematicsError, core
from elmcal.control import comau
from elmcal.data import measurements as M
from elmcal.control.cell import Cell

#: Configurations sampled at most for a pool before the volume is declared out of reach (or too small).
_MAX_TRIES = 2_000_000


def _segment_distance(a0, a1, b0, b1):
    """Distance between segments [a0, a1] and [b0, b1], row by row ((N, 3) each): the closest points
    of the two (Ericson, Real-Time Collision Detection 5.1.9), degenerate segments as points."""
    d1, d2, r = a1 - a0, b1 - b0, a0 - b0
    a, e, f = (d1 * d1).sum(1), (d2 * d2).sum(1), (d2 * r).sum(1)
    c, bb = (d1 * r).sum(1), (d1 * d2).sum(1)
    eps = 1e-12
    safe = lambda x: np.where(np.abs(x) > eps, x, 1.0)
    denom = a * e - bb * bb
    s = np.where((a > eps) & (e > eps) & (denom > eps), np.clip((bb * f - c * e) / safe(denom), 0, 1), 0.0)
    s = np.where((a > eps) & (e <= eps), np.clip(-c / safe(a), 0, 1), s)
    t = np.where(e > eps, (bb * s + f) / safe(e), 0.0)
    low, high = t < 0, t > 1
    t = np.clip(t, 0, 1)
    s = np.where((a > eps) & low, np.clip(-c / safe(a), 0, 1), s)
    s = np.where((a > eps) & high, np.clip((bb - c) / safe(a), 0, 1), s)
    return np.linalg.norm(r + s[:, None] * d1 - t[:, None] * d2, axis=1)


def link_radius_mm(robot) -> float:
    """The default radius of the links' capsules: 3 % of the chain's length (a UR10 50 mm, an NS 12-1.85 ~75 mm):
    a coarse check, thinner than the arm's thickest links and wider than its wrist's offsets."""
    P = np.asarray(robot.link_points(np.zeros(robot.dof)))[0]
    return 30.0 * float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())


def unsafe(robot, Q, floor_mm=0.0, radius_mm=None) -> dict:
    """Per configuration (N, dof) [rad], why it is no pose to run: 'floor' -- a joint origin or the TCP
    below the plane z = floor_mm of the robot's base frame (the first joint's origin, on the base,
    aside); 'links' -- two links' capsules (segments between consecutive joint origins, radius
    radius_mm) closer than their radii, for links joined through at least 2 radii of chain (closer ones
    touch at their joints by construction). floor_mm None: no floor. Returns {'floor': mask, 'links': mask}."""
    Q = np.ascontiguousarray(np.atleast_2d(Q), float)
    P = np.asarray(robot.link_points(Q)) * 1000.0  # (N, dof + 2, 3) [mm]
    floor = np.zeros(len(Q), bool) if floor_mm is None else (P[:, 2:, 2] < floor_mm - 1e-6).any(axis=1)
    r = link_radius_mm(robot) if radius_mm is None else float(radius_mm)
    m = P.shape[1] - 1  # segments
    length = np.linalg.norm(np.diff(P[0], axis=0), axis=1)  # the same for every configuration
    links = np.zeros(len(Q), bool)
    for a in range(m):
        for b in range(a + 2, m):
            # links joined through less than 2r of chain touch at their joints by construction
            if length[a + 1:b].sum() >= 2.0 * r:
                links |= _segment_distance(P[:, a], P[:, a + 1], P[:, b], P[:, b + 1]) < 2.0 * r
    return {"floor": floor, "links": links}


def sample_pool(cell: Cell, n: int, box_mm=None, seed: int = 0, safe=None) -> np.ndarray:
    """n joint configurations [rad], uniform within the joint limits (revolute joints within one
    turn, -180..180 deg, where the limits allow more), whose TCP lies in `box_mm` (user frame,
    x0,x1,y0,y1,z0,z1) when given and which `safe` (a mask of configurations) keeps. Raises InputError
    when the box holds none of them."""
    robot = cell.robot
    lo, hi = np.array(robot.lower_limits, float), np.array(robot.upper_limits, float)
    turn = np.where(cell.revolute, np.pi, np.inf)
    lo, hi = np.maximum(lo, -turn), np.minimum(hi, turn)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        bad = robot.joint(int(np.argmax(~(np.isfinite(lo) & np.isfinite(hi))))).joint_name
        raise InputError(f"plan: joint '{bad}' has no limits to sample within: give a pool file (--pool)")
    rng = np.random.default_rng(seed)
    b = None if box_mm is None else np.asarray(box_mm, float)
    if b is not None and (b.shape != (6,) or np.any(b[1::2] <= b[0::2])):
        raise InputError(f"box: expected x0,x1,y0,y1,z0,z1 with each max > min, got {list(b)}")
    out, got, tried = [], 0, 0
    while got < n:
        if tried >= _MAX_TRIES:
            where = ",".join(f"{v:g}" for v in b)
            checks = " and passes the pool's checks (floor, link capsules, IK branch)" if safe is not None else ""
            if got == 0:
                raise InputError(f"plan: the box {where} mm lies outside the reach of '{robot.name}': none of "
                                 f"{tried} configurations sampled within the joint limits puts the TCP inside{checks}")
            raise InputError(f"plan: the box {where} mm holds only {got} of {tried} sampled configurations of "
                             f"'{robot.name}'{' that pass the checks' if checks else ''}: give a smaller --pool-size, "
                             "a larger box" + (" or looser checks (--floor, --link-radius, --cnfg, --near)" if checks else ""))
        Q = rng.uniform(lo, hi, size=(50000, robot.dof))
        tried += len(Q)
        if b is not None:
            p = tcp_mm(cell, Q)
            Q = Q[np.all((p >= b[0::2]) & (p <= b[1::2]), axis=1)]
        if safe is not None and len(Q):
            Q = Q[safe(Q)]
        out.append(Q)
        got += len(Q)
    return np.vstack(out)[:n]


def tcp_poses(cell: Cell, Q) -> np.ndarray:
    """(N, 4, 4) TCP poses [m] in the user frame."""
    T = np.asarray(cell.robot.fk(np.ascontiguousarray(np.atleast_2d(Q), float))).reshape(-1, 4, 4)
    return np.linalg.inv(cell.uframe)[None] @ T


def tcp_mm(cell: Cell, Q) -> np.ndarray:
    return tcp_poses(cell, Q)[:, :3, 3] * 1000.0


def visible(cell: Cell, Q, p_tip_mm, tracker_mm, cone_deg: float, axis=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Mask of the poses whose reflector sees the tracker: the angle between the reflector's axis
    (`axis` in the tip frame, the flange normal by default) and the line to the tracker (a point in
    the user frame [mm]) is within `cone_deg`. Occlusion by the arm's own links is not checked."""
    Q = np.atleast_2d(Q)
    a = np.asarray(axis, float)
    if not np.isfinite(cone_deg) or not 0 < cone_deg <= 180:
        raise InputError(f"--cone: {cone_deg:g} deg is not an angle in (0, 180]")
    Tw = np.asarray(cell.robot.fk_chain(np.ascontiguousarray(Q, float))).reshape(-1, 4, 4)  # base -> tip
    Tu = np.linalg.inv(cell.uframe) @ cell.robot.T_world_base  # user frame <- base
    T = Tu[None] @ Tw
    p = (T[:, :3, :3] @ (np.asarray(p_tip_mm, float) / 1000.0) + T[:, :3, 3]) * 1000.0
    d = np.asarray(tracker_mm, float)[None] - p
    n = T[:, :3, :3] @ (a / np.linalg.norm(a))
    cos = np.einsum("ij,ij->i", d, n) / np.maximum(np.linalg.norm(d, axis=1), 1e-9)
    return cos >= np.cos(np.radians(cone_deg))


def plan(cell: Cell, Q, p_tip_mm=(0.0, 0.0, 0.0), options=None):
    """Choose poses from the pool Q [rad] (core.plan_poses): the measured point `p_tip_mm` in the tip
    frame, measured in the cell's user frame. Returns core.PlanResult (rows of Q in visiting order)."""
    Q = np.ascontiguousarray(np.atleast_2d(np.asarray(Q, float)))
    if Q.size == 0:
        raise InputError("plan: the pool of candidate poses is empty")
    T_meas_base = np.linalg.inv(cell.uframe) @ cell.robot.T_world_base
    return core.plan_poses(cell.robot, Q, T_meas_base, np.asarray(p_tip_mm, float) / 1000.0,
                           options if options is not None else core.PlanOptions())


def cnfg_strings(cell: Cell, Q) -> list:
    """The PDL2 configuration string of each pose: the closed-form solver's flags, '' for arms without one."""
    try:
        ik = AnalyticIK(cell.robot)
    except KinematicsError:
        return [""] * len(Q)
    return [comau.format_cnfg(ik.config_of(q)) for q in Q]


def in_branch(cell: Cell, Q, cnfg: str | None = None, near_deg=None, within_deg: float = 90.0) -> np.ndarray:
    """Mask of the configurations Q [rad] on one IK branch: `cnfg` (shoulder, elbow and wrist flags,
    for arms with a closed-form solver: the NS 12-1.85's 'S', 'E', 'W'), and/or every joint within
    `within_deg` of the configuration `near_deg` [deg] (any arm: the neighbourhood of a seed, e.g. the
    program's home). Raises InputError for a cnfg on an arm without closed-form branches."""
    Q = np.atleast_2d(np.asarray(Q, float))
    keep = np.ones(len(Q), bool)
    if cnfg is not None:
        try:
            ik = AnalyticIK(cell.robot)
        except KinematicsError:
            raise InputError(f"--cnfg: '{cell.robot.name}' has no closed-form IK branches to choose; give --near "
                             "J1,..,Jn (a configuration of the branch) instead") from None
        want = comau.parse_cnfg(cnfg).branch()
        keep &= np.array([ik.config_of(q).branch() == want for q in Q], bool)
    if near_deg is not None:
        near = np.asarray(near_deg, float)
        if near.shape != (cell.robot.dof,):
            raise InputError(f"--near: {near.size} joints, '{cell.robot.name}' has {cell.robot.dof}")
        keep &= np.all(np.abs(M.to_file_units(Q, M.joint_units(cell.robot)) - near) <= within_deg, axis=1)
    return keep


def write(path, cell: Cell, Q, pose, result, comments=()):
    """The plan as a measurement CSV without measured columns: pose (the pool's ids), the joints (j*_deg,
    jK_mm for a prismatic joint), the
    commanded TCP pose in the user frame (x_mm..z_mm, ZYZ e1_deg..e3_deg). Measure each row and
    add mx_mm, my_mm, mz_mm to calibrate."""
    T = tcp_poses(cell, Q)
    E = np.degrees([comau.matrix_to_zyz(t[:3, :3]) for t in T])
    M.write(path, joints=Q, joint_units=M.joint_units(cell.robot), xyz_mm=T[:, :3, 3] * 1000.0, orientation_deg=E, pose=pose,
            comments=list(comments) + [f"predicted position error after calibration: rms "
                                       f"{result.predicted_rms_m * 1e3:.4f} mm (model), "
                                       f"{result.predicted_measured_rms_m * 1e3:.4f} mm (as measured)"])
    return T, E


def write_pdl(path, name, cell: Cell, Q, T, E):
    """A PDL2 program that visits the planned poses (JNTP, with the POS for reference)."""
    from elmcal.control.pdl2 import export_pdl

    cn = cnfg_strings(cell, Q)
    export_pdl(path, name, T[:, :3, 3] * 1000.0, np.degrees(Q), E, cn, comau.transform_to_pos(cell.uframe)[:6],
               what="planned measurement poses")


# --- the job `elmcal plan` runs ------------------------------------------------------------

@dataclass
class PlanRequest:
    """What a plan is asked for, in the files' units (mm, deg): how many poses (or the error to reach),
    the candidates (a pool file, or sampled in `box`), what keeps a pose safe (the floor, the links'
    capsules, one IK branch), the unexplained level, the tracker's line of sight."""
    poses: int | None = None
    target_mm: float | None = None
    pool: str | None = None
    pool_size: int = 5000
    box: tuple | None = None
    seed: int = 0
    floor_mm: float | None = 0.0
    link_radius_mm: float | None = None
    cnfg: str | None = None
    near_deg: list | None = None
    within_deg: float = 90.0
    noise_mm: float | None = None
    from_calibration: str | None = None
    harmonics: int = field(default_factory=lambda: core.PlanOptions().harmonics)
    tracker_mm: tuple | None = None
    cone_deg: float = 30.0
    tool_start_mm: tuple = (0.0, 0.0, 0.0)
    reregister: int = 0


def unexplained_level(noise_mm=None, from_calibration=None) -> tuple:
    """The unexplained level [mm per coordinate] a plan assumes, and where it comes from (printed as the
    assumption): given, a previous calibration's kinematic candidate's held-out (else CV) RMS, or the core's
    conservative default."""
    import json

    if noise_mm is not None and from_calibration:
        raise InputError("--noise-mm and --from-calibration both give the unexplained level: give one")
    if noise_mm is not None:
        return noise_mm, "--noise-mm"
    if from_calibration:
        rep = json.loads(core.Calibration.load(from_calibration).report_json)
        for table in ("holdout", "cv"):
            kin = (rep.get(table) or {}).get("kinematic")
            if kin and kin.get("rms_mm"):
                return float(kin["rms_mm"]) / np.sqrt(3.0), f"the kinematic candidate's {table} RMS of {from_calibration}"
        raise InputError(f"--from-calibration {from_calibration}: the file's report has no kinematic candidate's "
                         "held-out or CV error (a calibration of elmcal calibrate with the kinematic candidate)")
    return core.PlanOptions().noise_m * 1e3, "a conservative level for real arms (--from-calibration FILE or " \
                                              "--noise-mm for yours)"


def candidate_pool(cell: Cell, req: PlanRequest, show=lambda stage, f: None) -> tuple:
    """The candidates: the pool file's configurations (checked as calibrate checks them) or sampled ones,
    through the one filter (the floor, the links' capsules, the IK branch). Returns (Q [rad], pose ids,
    the counts of what was left out and why, notes)."""
    from elmcal.data import plausibility

    counts = {"floor": 0, "links": 0, "branch": 0, "drawn": 0}
    in_branch(cell, np.zeros((1, cell.robot.dof)), req.cnfg, req.near_deg, req.within_deg)  # bad options first

    def safe(Q):
        bad = unsafe(cell.robot, Q, req.floor_mm, req.link_radius_mm)
        branch = in_branch(cell, Q, req.cnfg, req.near_deg, req.within_deg)
        counts["floor"] += int(bad["floor"].sum())
        counts["links"] += int((bad["links"] & ~bad["floor"]).sum())
        counts["branch"] += int((~branch & ~bad["floor"] & ~bad["links"]).sum())
        counts["drawn"] += len(Q)
        return ~(bad["floor"] | bad["links"]) & branch

    if req.pool:
        d = M.read(req.pool)
        Q = M.joints_for(d, cell.robot, req.pool, "the pool's joint configurations")
        # the checks calibrate makes of the same columns: radians labelled _deg, joints beyond the limits, and
        # enough distinct configurations for the plan asked for (calibrate would refuse the plan otherwise)
        plausibility.check_joints(cell.robot, Q, req.pool)
        plausibility.check_distinct(Q, req.pool, need=max(12, req.poses or 0), what="the plan")
        ids = np.asarray(d["pose"])
        keep = safe(Q)
        change = "--floor none / --link-radius / --cnfg / --near to change"
        if not keep.any():
            raise InputError(f"{req.pool}: every pose of the pool lies below the floor, folds onto itself or lies on "
                             f"another IK branch ({change})")
        notes = [] if keep.all() else [
            f"plan: {int((~keep).sum())} of {len(Q)} pool poses left out: {counts['floor']} below the floor, "
            f"{counts['links']} with two links closer than their capsules, {counts['branch']} on another IK branch "
            f"({change})"]
        return Q[keep], ids[keep], None, notes
    show("sampling the pool", 0.0)
    Q = sample_pool(cell, req.pool_size, req.box, seed=req.seed, safe=safe)
    return Q, np.arange(1, len(Q) + 1), counts, []


def plan_measurements(cell: Cell, req: PlanRequest, show=lambda stage, f: None) -> dict:
    """`elmcal plan`'s job: the candidates, those the tracker sees, the plan (core.plan_poses). Returns
    'result' (the core's PlanResult), 'Q' and 'ids' of the planned poses in visiting order, 'pool' and
    'visible' (candidate counts), 'noise_mm' and 'noise_source' (the assumption), 'excluded' (a sampled
    pool's counts, else None) and 'notes'."""
    noise_mm, source = unexplained_level(req.noise_mm, req.from_calibration)
    o = core.PlanOptions(poses=req.poses or 0, target_m=(req.target_mm or 0.0) / 1e3, noise_m=noise_mm / 1e3,
                         harmonics=req.harmonics)
    o.reregister_poses = req.reregister
    Q, ids, excluded, notes = candidate_pool(cell, req, show)
    n_pool = len(Q)
    if req.tracker_mm is not None:
        keep = visible(cell, Q, req.tool_start_mm, req.tracker_mm, req.cone_deg)
        if not keep.any():
            raise InputError(f"plan: none of the {n_pool} candidate poses is visible from the tracker at "
                             f"{','.join(f'{v:g}' for v in req.tracker_mm)} mm (cone {req.cone_deg:g} deg)")
        Q, ids = Q[keep], ids[keep]
    show(f"planning {req.poses or 'for ' + format(req.target_mm, 'g') + ' mm'} of {len(Q)} poses", 0.3)
    o.progress = lambda stage, f: show(stage, 0.3 + 0.7 * f)  # also where Ctrl-C ends it
    r = plan(cell, Q, req.tool_start_mm, o)
    sel = np.asarray(r.selected, int)
    return {"result": r, "Q": Q[sel], "ids": ids[sel], "pool": n_pool, "visible": len(Q), "noise_mm": noise_mm,
            "noise_source": source, "excluded": excluded, "notes": notes}
