"""`pos-to-jnt`, `jnt-to-pos`, `info`, `demo`: the kinematics commands."""
from __future__ import annotations

import sys

import numpy as np

from elmcal import AnalyticIK, InputError, IkStatus, KinematicsError, NumericIK, check_reachability, core, load_robot
from elmcal.control import comau
from elmcal.cli._args import _add_robot_args, _fmt, _setup, add_chain_args, emit


def register(sub) -> None:
    """The parsers of pos-to-jnt, jnt-to-pos, info and demo."""
    p = sub.add_parser("pos-to-jnt", help="PDL2 POS_TO_JNTP: a POS (mm, ZYZ deg) -> joints [deg]",
                       description="Inverse kinematics as the controller's POS_TO_JNTP: the TCP pose X Y Z [mm] "
                                   "E1 E2 E3 [ZYZ deg] in $UFRAME -> joints [deg]. Exit 3 when it is not reachable "
                                   "(the reason named: reach, joint limit, configuration).")
    _add_robot_args(p)
    p.add_argument("--cnfg", default="", help="configuration string, e.g. 'W' or 'S E W T4:1' (default: '', the "
                   "configuration nearest the zero position)")
    p.add_argument("values", nargs=6, metavar="X Y Z E1 E2 E3", type=float,
                   help="the POS: position [mm] and ZYZ Euler angles [deg] of the TCP in $UFRAME")
    p.set_defaults(func=cmd_pos_to_jnt)

    p = sub.add_parser("jnt-to-pos", help="PDL2 JNTP_TO_POS: joints [deg] -> POS and cnfg",
                       description="Forward kinematics as the controller's JNTP_TO_POS: joints [deg] -> the TCP "
                                   "POS in $UFRAME [mm, ZYZ deg] and its configuration string. Joints outside "
                                   "their limits: exit 3 with the joint named (--no-limits to compute anyway).")
    _add_robot_args(p)
    p.add_argument("--no-limits", action="store_true", help="compute the POS even for joints outside their limits")
    p.add_argument("joints", nargs="+", metavar="J", type=float, help="one angle per joint [deg] (A1 A2 ... A6)")
    p.set_defaults(func=cmd_jnt_to_pos)

    p = sub.add_parser("info", help="summary of a robot model: chain, joint limits, URDF digest",
                       description="The robot's chain (segments, axes, origins [mm]), joint limits [deg], "
                                   "URDF digest and the ELM SIMD level of this machine.")
    p.add_argument("--robot", default="ns12-185", help="preset name (ns12-185, ur10) or URDF path "
                   "(default: ns12-185)")
    add_chain_args(p)
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("demo", help="the main job on the built-in NS 12-1.85 (what `make demo` runs first)",
                       description="Robot model, the thesis's Appendix A pairs (FK and IK), and a kinematics "
                                   "benchmark; takes no options.")
    p.set_defaults(func=cmd_demo)

def cmd_pos_to_jnt(args) -> int:
    robot, fr = _setup(args)
    pos = [float(x) for x in args.values]
    if not np.all(np.isfinite(pos)):
        raise InputError("POS values must be finite")
    T_world_tcp = fr.uframe @ comau.pos_to_transform(*pos)
    cfg = comau.parse_cnfg(args.cnfg)
    try:
        ik = AnalyticIK(robot)
    except KinematicsError:
        ik = None
    if ik is not None:
        verdict = check_reachability(ik, T_world_tcp, cfg)
        if verdict.status not in (IkStatus.ok, IkStatus.singular):
            print(f"elmcal: error: POS({_fmt(pos, 3)}, '{args.cnfg}') is not reachable: {verdict.reason}",
                  file=sys.stderr)
            return 3
        q = verdict.q
    else:  # any other chain: numerical IK from the zero configuration
        res = NumericIK(robot).solve(T_world_tcp, np.zeros(robot.dof))
        if res.status != IkStatus.ok:
            print(f"elmcal: error: numerical IK did not converge (position error "
                  f"{res.position_error_m * 1000:.3f} mm)", file=sys.stderr)
            return 3
        q = res.q
    q_deg = np.degrees(q)
    if args.json:
        emit({"joints_deg": [round(float(v), 9) + 0.0 for v in q_deg]})
    else:
        print(f"JNT({_fmt(q_deg)})")
        if ik is not None and verdict.status == IkStatus.singular:
            print(f"warning: {verdict.reason}", file=sys.stderr)
    return 0


def cmd_jnt_to_pos(args) -> int:
    robot, fr = _setup(args)
    q = np.radians(np.array([float(x) for x in args.joints]))
    if q.size != robot.dof:
        raise InputError(f"expected {robot.dof} joint values, got {q.size}")
    if not args.no_limits and not robot.within_limits(q):
        lo, hi = np.degrees(robot.lower_limits), np.degrees(robot.upper_limits)
        qd = np.degrees(q)
        j = int(np.flatnonzero((qd < lo - 1e-7) | (qd > hi + 1e-7))[0])
        print(f"elmcal: error: joint {j + 1} ('{robot.joint_names[j]}') = {qd[j]:g} deg is outside its limits "
              f"[{lo[j]:g}, {hi[j]:g}] deg (--no-limits to compute the POS anyway)", file=sys.stderr)
        return 3
    T_uf_tcp = np.linalg.inv(fr.uframe) @ robot.fk(q)  # the model carries $BASE and $TOOL
    pos = comau.transform_to_pos(T_uf_tcp)
    try:
        cnfg = comau.format_cnfg(AnalyticIK(robot).config_of(q)) if robot.dof == 6 else ""
    except KinematicsError:
        cnfg = ""
    if args.json:
        emit({"pos": [round(float(v), 9) + 0.0 for v in pos], "cnfg": cnfg})
    else:
        print(f"POS({_fmt(pos)}, '{cnfg}')")
    return 0


def cmd_info(args) -> int:
    from elmcal import RobotModel, robot_urdf_path
    from elmcal.io import read_text

    path = robot_urdf_path(str(args.robot))
    leaves = RobotModel.urdf_leaves(read_text(path, "URDF file"), args.base_link, path)
    if len(leaves) > 1 and not args.tip_link:  # a tree: no chain until its tip is named
        if args.json:
            emit({"name": str(args.robot), "base_link": args.base_link or None, "chain": None,
                  "leaves": [{"link": l, "dof": n} for l, n in leaves]})
        else:
            print(f"{args.robot}: a tree with {len(leaves)} leaves below "
                  f"{repr(args.base_link) if args.base_link else 'its root'}; no chain until the tip is named "
                  "(--tip-link LINK, here and in every command with --robot):")
            for link, n in leaves:
                print(f"  {link:32s} {n} moving joint(s) from the base")
        return 0
    robot = load_robot(args.robot)
    if args.json:
        # limits in the file units their keys name: a rotation's in *_deg, a prismatic joint's in *_mm
        # (null in the other list)
        from elmcal.data import measurements as M

        units = M.units_of(robot.joint_columns)
        limits = {}
        for end in ("lower", "upper"):
            vals = M.to_file_units(getattr(robot, f"{end}_limits"), units)
            for u in ("deg", "mm"):
                limits[f"{end}_limits_{u}"] = [float(v) if k == u and np.isfinite(v) else None for v, k in zip(vals, units)]
        emit({
            "name": robot.name, "dof": robot.dof, "base_link": robot.base_link, "tip_link": robot.tip_link,
            "leaves": [{"link": l, "dof": n} for l, n in leaves],
            "joints": robot.joint_names, "joint_columns": robot.joint_columns, "urdf_digest": robot.urdf_digest(),
            **limits, "elm_simd_level": core.simd_level(),
        })
    else:
        print(robot.summary(), end="")
        if len(leaves) > 1:
            print(f"the URDF is a tree: the chain ends at {robot.tip_link!r}; its other leaves: "
                  + ", ".join(f"{l} ({n} joints)" for l, n in leaves if l != robot.tip_link))
        print(f"ELM kernels: {core.simd_level()} (set ELMCAL_SIMD=baseline to force the portable ones)")
    return 0


def cmd_demo(args) -> int:
    from elmcal.twin import bench, thesis

    robot = load_robot(thesis.ROBOT)
    print("== Robot model ==")
    print(robot.summary(), end="")
    print("\n== Thesis Appendix A: joints -> POS in $UFRAME = POS(0,0,0,0,0,30,''), and POS -> joints ('W') ==")
    print(f"  {'point':>5}  {'printed POS [mm]':<22} {'FK POS [mm, deg]':<42} {'|dp| [mm]':>9} {'IK max|dq| [deg]':>16}")
    worst_p = worst_q = 0.0
    for r in thesis.appendix_a_check(robot):
        p = r["row"]["pos"]
        worst_p, worst_q = max(worst_p, r["fk_error_mm"]), max(worst_q, r["ik_max_joint_error_deg"])
        print(f"  {r['point']:>5}  ({p[0]:5.0f},{p[1]:5.0f},{p[2]:5.0f})      "
              f"({_fmt(r['fk_pos'], 3):<38}) {r['fk_error_mm']:9.4f} {r['ik_max_joint_error_deg']:16.4f}")
    print(f"  worst: FK {worst_p:.4f} mm (test bound 0.02), IK {worst_q:.4f} deg (test bound 0.005)")
    print("\n== Kinematics timings through Python (this machine) ==")
    t = bench.kinematics_timings(robot, n_single=2000, n_batch=10000, n_kdl=200)
    print(bench.format_table(t, "  per call; *_batch = one vectorised call over N = 10,000, per item"))
    print(f"\n== ELM kernels: {core.simd_level()} (ELMCAL_SIMD=baseline forces the portable ones) ==")
    return 0
