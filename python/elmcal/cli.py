"""The ``elmcal`` command line. Files, arguments and reports use mm and degrees."""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from . import AnalyticIK, Error, InputError, IkStatus, KinematicsError, NumericIK, check_reachability, load_robot
from . import comau


def _pos_arg(what):
    def parse(text):
        try:
            return comau.parse_pos(text, what)
        except InputError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
    return parse


def _add_robot_args(p):
    p.add_argument("--robot", default="ns12-185", help="preset name or URDF path (default: ns12-185)")
    p.add_argument("--base", type=_pos_arg("--base"), metavar="X,Y,Z,E1,E2,E3",
                   help="$BASE: world -> robot base [mm, ZYZ deg]")
    p.add_argument("--uframe", type=_pos_arg("--uframe"), metavar="X,Y,Z,E1,E2,E3",
                   help="$UFRAME: world -> user frame [mm, ZYZ deg]")
    p.add_argument("--tool", type=_pos_arg("--tool"), metavar="X,Y,Z,E1,E2,E3",
                   help="$TOOL: flange -> TCP [mm, ZYZ deg]")
    p.add_argument("--json", action="store_true", help="print only one JSON object on stdout")


def _setup(args):
    fr = comau.frames(args.base, args.uframe, args.tool)
    robot = load_robot(args.robot).with_base(fr.base).with_tool(fr.tool)
    return robot, fr


def _fmt(v, nd=3):
    return ", ".join(f"{x:.{nd}f}" for x in v)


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
        print(json.dumps({"joints_deg": [round(float(v), 9) + 0.0 for v in q_deg]}))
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
    T_uf_tcp = np.linalg.inv(fr.uframe) @ robot.fk(q)  # the model carries $BASE and $TOOL
    pos = comau.transform_to_pos(T_uf_tcp)
    try:
        cnfg = comau.format_cnfg(AnalyticIK(robot).config_of(q)) if robot.dof == 6 else ""
    except KinematicsError:
        cnfg = ""
    if args.json:
        print(json.dumps({"pos": [round(float(v), 9) + 0.0 for v in pos], "cnfg": cnfg}))
    else:
        print(f"POS({_fmt(pos)}, '{cnfg}')")
    return 0


def cmd_info(args) -> int:
    robot = load_robot(args.robot)
    if args.json:
        print(json.dumps({
            "name": robot.name, "dof": robot.dof, "base_link": robot.base_link, "tip_link": robot.tip_link,
            "joints": robot.joint_names, "urdf_digest": robot.urdf_digest(),
            "lower_limits_deg": [float(np.degrees(v)) if np.isfinite(v) else None for v in robot.lower_limits],
            "upper_limits_deg": [float(np.degrees(v)) if np.isfinite(v) else None for v in robot.upper_limits],
        }))
    else:
        print(robot.summary(), end="")
    return 0


def cmd_demo(args) -> int:
    from . import bench, thesis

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
    return 0


def cmd_thesis(args) -> int:
    from . import thesis

    if args.seeds < 1:
        raise InputError(f"--seeds must be at least 1, got {args.seeds}")
    res = thesis.study(args.seeds)
    plots = []
    if args.plots:
        from . import plots as P

        plots = P.thesis_plots(res, args.plots)
    sims = res["simulations"]
    if args.json:
        out = {k: v for k, v in res.items() if not k.startswith("_")}
        out["plots"] = plots
        print(json.dumps(out))
        return 0
    print(f"== Thesis study: NS 12-1.85, upper arm +2 mm, forearm +3 mm; {res['n_poses']} poses "
          f"POS(x,y,z,0,90,0,'W') in $UFRAME 30 deg, {res['n_train']} train / rest test; "
          f"{res['seeds']} seeds ==")
    print(f"  unreachable poses per seed (dropped): at most {res['unreachable_per_seed_max']}")
    print(f"  {'simulation':<24} {'train RMSE':>11} {'test RMSE':>16} {'thesis':>15} "
          f"{'test mean|r|':>12} {'test max|r|':>11} {'|e| RMS':>8} {'fit [ms]':>8} {'L':>5}")
    for k, v in sims.items():
        th = v["thesis_train_rmse_mm"]
        tt = v["thesis_test_rmse_mm"]
        thesis_txt = "" if th is None else f"{th:.4f}/{tt:.4f}" if tt is not None else f"{th:.4f}/  -   "
        hid = sorted(set(v["hidden"]))
        print(f"  {v['description']:<24} {v['train_rmse_mm']:11.4f} {v['test_rmse_mm']:9.4f}±{v['test_rmse_mm_std']:.4f}"
              f" {thesis_txt:>15} {v['test_mean_abs_mm']:12.4f} {v['test_max_abs_mm']:11.4f}"
              f" {v['target_rms_mm']:8.3f} {v['train_time_s'] * 1e3:8.2f} {'/'.join(map(str, hid)):>5}")
    print("  [mm]; mean over seeds, ± = standard deviation over seeds; |r| = |target - prediction| per test pose;")
    print("  '|e| RMS' = RMS of the target itself (what an uncompensated robot shows); thesis ΔZ test figure")
    print("  is printed as 0.1138, a copy of ΔY's, so none is given. Multi-output rows: RMS of the 3-D residual.")
    ratio = sims["dx"]["test_rmse_mm"] / sims["xyz"]["test_rmse_mm"]
    print(f"  XYZ -> (ΔX,ΔY,ΔZ) is {ratio:.0f}x better than ΔX from X (test RMSE).")
    for p in plots:
        print(f"  wrote {p}")
    return 0


def cmd_elm_train(args) -> int:
    from . import io
    from .elm import ELMClassifier, ELMRegressor, save

    t, X = io.read_elm_text(args.file)
    kw = dict(n_hidden=args.hidden, activation=args.activation, init=args.init, solver=args.solver,
              alpha=args.alpha, random_state=args.seed)
    est = (ELMRegressor if args.type == "regression" else ELMClassifier)(**kw)
    est.fit(X, t if args.type == "regression" else t.astype(np.int64))
    rep = est.fit_report_
    acc = rep.train_rmse if args.type == "regression" else rep.train_accuracy
    save(args.output, est, inputs=[f"x{i}" for i in range(X.shape[1])],
         outputs=["target"] if args.type == "regression" else [f"class_{c}" for c in est.classes_])
    print(f"TrainingTime = {rep.train_time_s:.6f} s")
    print(f"TrainingAccuracy = {acc:.6g}" + (" (RMSE)" if args.type == "regression" else " (correct rate)"))
    print(f"wrote {args.output}")
    return 0


def cmd_elm_predict(args) -> int:
    import time

    from . import io
    from .elm import load

    elm, meta = load(args.model)
    t, X = io.read_elm_text(args.file)
    if X.shape[1] != elm.n_inputs:
        raise InputError(f"{args.file}: {X.shape[1]} input columns, the model expects {elm.n_inputs}")
    t0 = time.perf_counter()
    Y = elm.predict(X)
    dt = time.perf_counter() - t0
    if elm.labels:
        classes = np.array([int(c.split("_", 1)[1]) for c in meta.outputs])
        pred = classes[np.argmax(Y, axis=1)]
        acc, kind = float(np.mean(pred == t)), "correct rate"
    else:
        pred = Y[:, 0]
        acc, kind = float(np.sqrt(np.mean((t - pred) ** 2))), "RMSE"
    if args.output:
        io.write_text_atomic(args.output, "".join(f"{v:.10g}\n" for v in pred))
    print(f"TestingTime = {dt:.6f} s")
    print(f"TestingAccuracy = {acc:.6g} ({kind})")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="elmcal", description="Absolute calibration of industrial robot arms.")
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("pos-to-jnt", help="PDL2 POS_TO_JNTP: POS (mm, ZYZ deg) -> joints [deg]")
    _add_robot_args(p)
    p.add_argument("--cnfg", default="", help="configuration string, e.g. 'W' or 'S E W T4:1'")
    p.add_argument("values", nargs=6, metavar="X Y Z E1 E2 E3", type=float)
    p.set_defaults(func=cmd_pos_to_jnt)

    p = sub.add_parser("jnt-to-pos", help="PDL2 JNTP_TO_POS: joints [deg] -> POS and cnfg")
    _add_robot_args(p)
    p.add_argument("joints", nargs="+", metavar="J", type=float)
    p.set_defaults(func=cmd_jnt_to_pos)

    p = sub.add_parser("info", help="summary of a robot model")
    p.add_argument("--robot", default="ns12-185")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("thesis", help="the thesis's four simulations and the models it should have used")
    p.add_argument("--seeds", type=int, default=20, help="datasets/weight draws to average over (default 20)")
    p.add_argument("--plots", metavar="DIR", help="write the figure 20-23 analogs and a before/after plot here")
    p.add_argument("--json", action="store_true", help="print only one JSON object on stdout")
    p.set_defaults(func=cmd_thesis)

    pe = sub.add_parser("elm", help="the thesis's elm_train / elm_predict on its text format")
    esub = pe.add_subparsers(dest="elm_command", required=True)
    p = esub.add_parser("train", help="train on FILE (first column target, the rest inputs)")
    p.add_argument("file")
    p.add_argument("--type", choices=["regression", "classification"], default="regression")
    p.add_argument("--hidden", type=lambda v: v if v == "auto" else int(v), default=20)
    p.add_argument("--activation", default="sig", choices=["sig", "sin", "hardlim", "tanh", "rbf"])
    p.add_argument("--init", default="huang", choices=["huang", "standardized"])
    p.add_argument("--solver", default="cod", choices=["cod", "ridge"])
    p.add_argument("--alpha", type=float, default=1e-6, help="ridge lambda (--solver ridge)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("-o", "--output", required=True, metavar="MODEL")
    p.set_defaults(func=cmd_elm_train)
    p = esub.add_parser("predict", help="predict FILE with MODEL, print time and accuracy")
    p.add_argument("model")
    p.add_argument("file")
    p.add_argument("-o", "--output", metavar="OUT", help="write one prediction per line")
    p.set_defaults(func=cmd_elm_predict)

    p = sub.add_parser("demo", help="the main job on the built-in NS 12-1.85 (what `make demo` runs)")
    p.set_defaults(func=cmd_demo)
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except Error as e:
        print(f"elmcal: error: {e}", file=sys.stderr)
        return 2
