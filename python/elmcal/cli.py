"""The ``elmcal`` command line. Files, arguments and reports use mm and degrees."""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from . import AnalyticIK, Error, InputError, IkStatus, KinematicsError, NumericIK, check_reachability, load_robot
from . import comau, core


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
            "elm_simd_level": core.simd_level(),
        }))
    else:
        print(robot.summary(), end="")
        print(f"ELM kernels: {core.simd_level()} (set ELMCAL_SIMD=baseline to force the portable ones)")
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
    print(f"\n== ELM kernels: {core.simd_level()} (ELMCAL_SIMD=baseline forces the portable ones) ==")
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


def _box(text):
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--box: '{text}' is not six numbers x0,x1,y0,y1,z0,z1") from None
    if len(v) != 6:
        raise argparse.ArgumentTypeError(f"--box: expected x0,x1,y0,y1,z0,z1 [mm], got {len(v)} values")
    return tuple(v)


def _triple(what):
    def parse(text):
        try:
            v = tuple(float(x) for x in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what}: '{text}' is not three numbers") from None
        if len(v) != 3:
            raise argparse.ArgumentTypeError(f"{what}: expected 3 comma-separated values, got {len(v)}")
        return v
    return parse


def _add_cell_args(p, twin=True, box=True):
    p.add_argument("--robot", default="ns12-185", help="preset name or URDF path (default: ns12-185)")
    p.add_argument("--uframe", type=_pos_arg("--uframe"), default=None, metavar="X,Y,Z,E1,E2,E3",
                   help="user frame of targets and measurements [mm, ZYZ deg] (default: ns12-185 the thesis's "
                        "0,0,0,0,0,30; other robots 0,0,0,0,0,0)")
    p.add_argument("--cnfg", default=None, help="arm configuration for IK (default: ns12-185 W, others none)")
    p.add_argument("--orientation", type=_triple("--orientation"), default=None, metavar="E1,E2,E3",
                   help="TCP orientation of the poses, ZYZ deg (default: ns12-185 0,90,0; others 0,180,0)")
    if twin:
        p.add_argument("--twin", default=None, help="twin preset (thesis, realistic, ur10) or TOML file "
                                                    "(default: realistic for ns12-185, ur10 for ur10)")
        p.add_argument("--twin-seed", type=int, default=1, help="seed of the twin's noise (default 1)")
    if box:
        p.add_argument("--box", type=_box, default=None, metavar="X0,X1,Y0,Y1,Z0,Z1",
                       help="measurement volume [mm] in the user frame (default: ns12-185 the thesis's "
                            "800,1400,-600,399,312,1311; ur10 -500,500,400,900,100,700)")


def _add_compensation_args(p: argparse.ArgumentParser) -> None:
    """A calibration, a CSV of targets and where to write the commands (compensate, export-pdl)."""
    p.add_argument("model", help="calibration file (elmcal calibrate / fit), or an elmcal-model file")
    p.add_argument("targets", help="CSV with x_mm,y_mm,z_mm (and optionally e1_deg,e2_deg,e3_deg) per target")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--robot", default=None, help="check the calibration's robot (preset or URDF); for "
                                                   "elmcal-model files the robot (default ns12-185)")
    p.add_argument("--uframe", type=_pos_arg("--uframe"), default=None, metavar="X,Y,Z,E1,E2,E3",
                   help="user frame of the targets in the base frame [mm, ZYZ deg] (default: the file's cell)")
    p.add_argument("--cnfg", default=None, help="arm configuration for the first IK (default: the file's cell)")
    p.add_argument("--orientation", type=_triple("--orientation"), default=None, metavar="E1,E2,E3",
                   help="TCP orientation of targets that give none, ZYZ deg (default: the file's cell)")
    max_corr_mm = core.CompensatorOptions().max_correction_m * 1000.0  # the C++ default
    p.add_argument("--max-correction", type=float, default=max_corr_mm,
                   help=f"bound on each correction [mm] (default {max_corr_mm:g})")
    p.add_argument("--policy", choices=["skip", "clamp"], default="skip",
                   help="outside a learned part's domain: leave it out, or hold it at the edge (default skip)")


def _cell(args):
    """The cell of a simulation command: the options given, the robot's defaults for the rest."""
    from . import workflow as W

    robot = load_robot(args.robot)
    d = W.cell_defaults(args.robot)  # a preset name; a URDF path gets the generic defaults
    for k in ("uframe", "cnfg", "orientation", "box"):
        if hasattr(args, k) and getattr(args, k) is None:
            setattr(args, k, d[k])
    if hasattr(args, "box") and args.box is None:
        raise InputError(f"robot '{robot.name}' has no default measurement volume: give --box X0,X1,Y0,Y1,Z0,Z1 [mm]")
    if hasattr(args, "twin") and args.twin is None:
        if d["twin"] is None:
            raise InputError(f"robot '{robot.name}' has no default twin: give --twin FILE.toml")
        args.twin = d["twin"]
    return W.Cell(robot, args.uframe, args.cnfg, args.orientation, d["home_deg"])


def _twin(args, cell):
    from .twin import Twin

    return Twin.from_preset(args.twin, cell.robot, seed=args.twin_seed)


def _print_stats(label, st):
    print(f"  {label:<8} mean {st['mean_mm']:.4f}  rms {st['rms_mm']:.4f}  p95 {st['p95_mm']:.4f}  "
          f"max {st['max_mm']:.4f} mm")


def cmd_simulate(args) -> int:
    from . import measurements as M
    from . import workflow as W

    cell = _cell(args)
    twin = _twin(args, cell)
    d = W.simulate(cell, twin, args.poses, args.box, seed=args.seed, dropout=args.dropout)
    M.write(args.output, joints_deg=d["joints_deg"], xyz_mm=d["xyz_mm"], orientation_deg=d["orientation_deg"],
            measured_mm=d["measured_mm"],
            comments=[f"elmcal simulate: robot {args.robot}, twin {args.twin} (seed {args.twin_seed}), "
                      f"uframe {','.join(f'{v:g}' for v in args.uframe)}, cnfg '{args.cnfg}'",
                      f"programmed {d['n_programmed']}, unreachable {d['n_unreachable']}, dropped {d['n_dropped']}"])
    summary = {"n": int(len(d["xyz_mm"])), "n_programmed": d["n_programmed"], "n_unreachable": d["n_unreachable"],
               "n_dropped": d["n_dropped"], "output": args.output}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"wrote {args.output}: {summary['n']} poses ({d['n_unreachable']} unreachable, "
              f"{d['n_dropped']} dropped of {d['n_programmed']} programmed)")
    return 0


def cmd_fit(args) -> int:
    import warnings

    from . import measurements as M
    from . import workflow as W

    data = M.read(args.data)
    cell = _cell(args)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        est, X, names = W.fit(data, inputs=args.inputs, hidden=args.hidden, solver=args.solver, seed=args.seed,
                              path=args.data)
    W.save_fit(args.output, est, X, names, cell)
    E = W.errors_mm(data, args.data)
    res = {"n": int(len(X)), "inputs": names, "hidden": int(est.hidden_), "lambda": float(est.alpha_),
           "train": W.error_stats(E - est.predict(X)), "before": W.error_stats(E),
           "train_time_s": est.fit_report_.train_time_s, "output": args.output,
           "warnings": [str(w.message) for w in caught]}
    if est.selection_ is not None:
        res["loo_rmse_mm"] = float(est.selection_.loo_rmse)
    if args.json:
        print(json.dumps(res))
        return 0
    for w in res["warnings"]:
        print(f"warning: {w}", file=sys.stderr)
    print(f"fitted {args.inputs} -> (dx, dy, dz) on {res['n']} poses: {res['hidden']} neurons, lambda {res['lambda']:.1e}"
          + (f", LOO RMSE {res['loo_rmse_mm']:.4f} mm per axis" if "loo_rmse_mm" in res else ""))
    _print_stats("before", res["before"])
    _print_stats("train", res["train"])
    print(f"wrote {args.output}")
    return 0


def _is_calibration(path):
    from .io import is_calibration_file

    return is_calibration_file(path)


def cmd_evaluate(args) -> int:
    from . import measurements as M
    from . import workflow as W

    data = M.read(args.data)
    from . import calibration as C

    if _is_calibration(args.model) and C.Calibration.load(args.model).cell.targets_in_measurement_frame:
        res = C.evaluate_file(args.model, data, args.data, args.reregister)  # a calibration of `calibrate`
    else:  # an error model of `fit`: measurements in its user frame
        if args.reregister:
            raise InputError("--reregister applies to calibrations made by elmcal calibrate (tracker frame); "
                             f"{args.model} is an error model of elmcal fit (user frame)")
        res = W.evaluate(args.model, data, args.data)
    if args.json:
        print(json.dumps(res))
        return 0
    if "reregistered_on" in res:
        print(f"{args.data}: re-registered on {res['reregistered_on']} poses spread over the file, evaluated on "
              f"the other {res['n']}")
    if "kind" in res:
        print(f"{args.data}: {res['n']} poses; before: nominal robot (registered), after: calibration "
              f"'{res['kind']}' ({res['in_domain_fraction'] * 100:.0f} % of the poses inside the domain of its "
              "learned parts)")
    else:
        print(f"{args.data}: {res['n']} poses; error |e| before and |e - e_hat| after the model")
    _print_stats("before", res["before"])
    _print_stats("after", res["after"])
    return 0


def _calibration_for(args):
    """The calibration a command uses, with the cell options the user gave (else the file's)."""
    from . import calibration as C

    if _is_calibration(args.model):
        cal = C.Calibration.load(args.model)
        if args.robot is not None:
            r = load_robot(args.robot)
            if r.urdf_digest() != cal.nominal_urdf_digest:
                raise InputError(f"{args.model} belongs to robot '{cal.nominal.name}' (URDF digest "
                                 f"{cal.nominal_urdf_digest}), not to '{r.name}' (digest {r.urdf_digest()})")
    else:
        comp = core.Compensator.from_model_file(args.model, core.CompensatorOptions(),
                                                 load_robot(args.robot or "ns12-185"),
                                                 comau.pos_to_transform(*(args.uframe or comau.THESIS_UFRAME)),
                                                 args.cnfg if args.cnfg is not None else "W")
        cal = comp.calibration
    cell = cal.cell
    if args.uframe is not None:
        cell.targets_in_measurement_frame = False
        cell.T_base_uframe = comau.pos_to_transform(*args.uframe)
    if args.cnfg is not None:
        cell.cnfg = args.cnfg
    if args.orientation is not None:
        cell.orientation_zyz_deg = np.asarray(args.orientation, float)
    return cal.with_cell(cell)


def _compensated(args, what):
    """Targets of args.targets compensated through the calibration: (data, cal, out, keep)."""
    from . import calibration as C
    from . import measurements as M

    cal = _calibration_for(args)
    data = M.read(args.targets)
    xyz = M.require(data, "xyz_mm", args.targets, what)
    ori = data.get("orientation_deg")
    o = ori if ori is not None else cal.cell.orientation_zyz_deg
    opts = core.CompensatorOptions(max_correction_m=args.max_correction / 1000.0,
                                    policy=getattr(core.DomainPolicy, getattr(args, "policy", "skip")))
    seeds = np.radians(data["joints_deg"]) if data.get("joints_deg") is not None else None  # planned joints
    if seeds is not None and seeds.shape[1] != cal.dof:
        raise InputError(f"{args.targets}: {seeds.shape[1]} joint columns, the calibration's robot has {cal.dof}")
    out = C.compensate(cal, xyz, o, seed_q=seeds, options=opts)
    out["orientation_deg"] = np.broadcast_to(np.asarray(o, float), xyz.shape)
    keep = np.array([st not in ("unreachable", "invalid_input") for st in out["status"]])
    return data, cal, out, keep


def cmd_compensate(args) -> int:
    from . import measurements as M

    data, cal, out, keep = _compensated(args, "compensation")
    counts = {k: out["status"].count(k) for k in sorted(set(out["status"]))}
    _report_dropped(data["pose"], keep)
    if not keep.any():
        raise InputError(f"{args.targets}: no target could be compensated ({counts}); nothing written")
    frame = "measurement frame" if cal.cell.targets_in_measurement_frame else "user frame"
    M.write(args.output, xyz_mm=out["xyz_mm"][keep], joints_deg=out["joints_deg"][keep],
            pose=[p for p, k in zip(data["pose"], keep) if k], orientation_deg=out["orientation_deg"][keep],
            comments=[f"elmcal compensate: calibration {args.model} ({cal.kind}); targets {args.targets} in the "
                      f"{frame}; x_mm.. are the nominal controller's commanded TCP positions in that frame",
                      "status: " + json.dumps(counts)])
    xyz = data["xyz_mm"]
    if args.json:
        print(json.dumps({"n": int(len(xyz)), "status": counts, "output": args.output,
                          "max_correction_mm": float(np.linalg.norm(out["xyz_mm"][keep] - xyz[keep], axis=1).max())}))
    else:
        print(f"wrote {args.output}: {int(keep.sum())} commands; status {counts}")
    return 0


def cmd_validate(args) -> int:
    import os
    import tempfile

    from . import workflow as W

    cell = _cell(args)
    twin = _twin(args, cell)
    model = args.model or os.path.join(tempfile.mkdtemp(prefix="elmcal-validate-"), "model.json")
    res = W.krypton_validate(cell, twin, model, n_programmed=args.poses, n_validation=args.validation,
                             box_mm=args.box, inputs=args.inputs, dropout=args.dropout,
                             seed=args.seed)
    plot = None
    if args.plots:
        from . import plots as P

        plot = P.validation_plot(res, f"{args.plots}/validation_{args.twin if args.twin in ('thesis', 'realistic') else 'twin'}.png",
                                 f"Krypton protocol on twin '{args.twin}': {res['n_identification']} identification, "
                                 f"{res['n_validation']} validation poses ({args.inputs} model)")
    res = {k: v for k, v in res.items() if not k.startswith("_")}
    if plot:
        res["plot"] = plot
    if args.json:
        print(json.dumps(res))
        return 0
    print(f"Krypton protocol on twin '{args.twin}': {res['n_programmed']} programmed, {res['n_dropped']} dropped, "
          f"{res['n_unreachable']} unreachable -> identification on {res['n_identification']}, validation on "
          f"{res['n_validation']} other poses ({args.inputs} model, {res['hidden']} neurons)")
    _print_stats("pre", res["pre"])
    _print_stats("post", res["post"])
    print(f"  mean error {res['pre']['mean_mm'] / res['post']['mean_mm']:.0f}x smaller; compensation status "
          f"{res['compensation_status']}; model {res['model']}")
    if plot:
        print(f"  wrote {plot}")
    return 0


def cmd_iso9283(args) -> int:
    from . import workflow as W

    cell = _cell(args)
    twin = _twin(args, cell)
    box = args.box
    before = W.iso9283(cell, twin, None, args.cycles, box)
    res = {"before": before}
    if args.model:
        res["after"] = W.iso9283(cell, twin, W.compensator(args.model, cell), args.cycles, box)
    if args.json:
        print(json.dumps(res))
        return 0
    print(f"ISO 9283 on twin '{args.twin}': 5 poses, {args.cycles} cycles")
    for k, r in res.items():
        print(f"  {k:<7} " + "  ".join(f"{p['pose']}: AP {p['AP_mm']:.4f} RP {p['RP_mm']:.4f}" for p in r["poses"]))
        print(f"          max AP {r['AP_max_mm']:.4f} mm, max RP {r['RP_max_mm']:.4f} mm")
    return 0


def cmd_export_pdl(args) -> int:
    from . import workflow as W

    data, cal, out, keep = _compensated(args, "export-pdl")
    counts = {k: out["status"].count(k) for k in sorted(set(out["status"]))}
    bad = [st not in ("ok", "clamped", "outside_domain") for st in out["status"]]
    if any(bad):
        raise InputError(f"{args.targets}: {sum(bad)} target(s) could not be compensated ({counts}); nothing written")
    outside = [p for p, st in zip(data["pose"], out["status"]) if st == "outside_domain"]
    if outside:
        print(f"warning: {len(outside)} target(s) outside the calibration's domain, compensated without its learned "
              "parts (--policy clamp holds them at the edge): pose " + ", ".join(map(str, outside[:20]))
              + (" ..." if len(outside) > 20 else ""), file=sys.stderr)
    if args.uframe is not None:  # $UFRAME as the user wrote it
        uf = args.uframe
    else:
        uf = [round(float(v), 6) + 0.0 for v in comau.transform_to_pos(cal.T_base_targets)]
        if abs(uf[4]) < 1e-9:  # a turn about z alone: written as the last angle, like the thesis's POS(0,0,0,0,0,30,'')
            uf[3], uf[5] = 0.0, round(uf[3] + uf[5], 6) + 0.0
    W.export_pdl(args.output, args.name, out["xyz_mm"], out["joints_deg"], out["orientation_deg"],
                 cal.cell.cnfg, uf)
    print(f"wrote {args.output}: {len(out['xyz_mm'])} compensated POS and JNTP")
    return 0


def cmd_convert(args) -> int:
    from . import ipa

    if args.source != "ipa":
        raise InputError(f"--from: unknown source format '{args.source}' (known: ipa)")
    n = ipa.convert(args.file, args.output)
    print(f"wrote {args.output}: {n} poses (measured points in the tracker frame: register with elmcal calibrate)")
    return 0


def _progress(args):
    """A progress line per stage on stderr (silent with --json or --quiet)."""
    if getattr(args, "json", False) or getattr(args, "quiet", False):
        return None
    last = [None]

    def show(stage, _fraction):
        if stage != last[0]:
            last[0] = stage
            print(f"  ... {stage}", file=sys.stderr, flush=True)
    return show


def cmd_calibrate(args) -> int:
    from . import calibration as C
    from . import measurements as M

    data = M.read(args.data)
    Q = np.radians(M.require(data, "joints_deg", args.data, "calibration"))
    P = M.require(data, "measured_mm", args.data, "calibration")
    robot = load_robot(args.robot)
    if Q.shape[1] != robot.dof:
        raise InputError(f"{args.data}: {Q.shape[1]} joint columns, robot '{robot.name}' has {robot.dof} joints")
    if args.holdout_every < 0 or args.holdout_every == 1:
        raise InputError(f"--holdout-every must be 0 (none) or at least 2, got {args.holdout_every}")
    n = len(Q)
    test = (np.arange(n) % args.holdout_every == args.holdout_every - 1) if args.holdout_every > 1 else np.zeros(n, bool)
    tr = ~test
    kinds = tuple(args.candidates.split(",")) if args.candidates else C.CANDIDATES
    cal, rep = C.calibrate(robot, Q[tr], P[tr], args.tool_start, kinds, args.cv, args.robust, args.seed,
                           progress=_progress(args))
    holdout = {}
    if test.any():
        for kd in [k for k in kinds if k in ("nominal", "kinematic")] + [rep["chosen"]]:
            if kd in holdout:
                continue
            c = cal if kd == rep["chosen"] else C.fit_candidate(kd, robot, Q[tr], P[tr], args.tool_start,
                                                                args.robust, args.seed)
            holdout[kd] = C.error_stats(P[test] - C.predict_mm(c, Q[test]))
    rep["holdout"] = holdout
    rep["n_holdout"] = int(test.sum())
    d = json.loads(cal.to_json())
    d["report"] = {k: v for k, v in rep.items() if k != "identification"}
    d["report"]["data"] = args.data
    from .io import write_text_atomic

    write_text_atomic(args.output, json.dumps(d, indent=1))
    if args.urdf:
        write_text_atomic(args.urdf, C.calibrated_urdf(robot, cal))
    if args.json:
        print(json.dumps(rep))
        return 0
    print(f"calibration of '{robot.name}' on {rep['n']} poses ({rep['n_holdout']} held out, every "
          f"{args.holdout_every}th); {args.cv}-fold CV on the training poses [mm]:")
    print(f"  {'model':<24} {'mean':>8} {'p95':>8} {'max':>8} {'fit [s]':>8}")
    for kd, st in rep["cv"].items():
        mark = "  <- chosen" if kd == rep["chosen"] else ""
        print(f"  {kd:<24} {st['mean_mm']:8.4f} {st['p95_mm']:8.4f} {st['max_mm']:8.4f} {st['time_s']:8.2f}{mark}")
    print(f"  chosen '{rep['chosen']}': {rep['reason']}")
    ident = rep.get("identification")
    if ident:
        dropped = [p["name"] for p in ident["params"] if not p["identified"]]
        print(f"  identification: {ident['rank']} parameters identified, {len(dropped)} not identifiable "
              f"(in the file, each with its reason); observability index {ident['observability_index']:.3g}, "
              f"condition {ident['condition_number']:.3g}; RMS {ident['rms_start_mm']:.4f} -> "
              f"{ident['rms_final_mm']:.4f} mm; {ident['outliers']} outlier(s); {ident['time_s']:.2f} s")
    jh = rep.get("joint_harmonics")
    if jh:
        print(f"  joint harmonics: K = {jh['harmonics']} on joints {jh['joints']}, lambda {jh['lambda']:g}; "
              f"CV RMS {jh['cv_rms_none_mm']:.4f} -> {jh['cv_rms_mm']:.4f} mm; {jh['time_s']:.2f} s")
    if holdout:
        print("  held-out poses [mm]:")
        for kd, st in holdout.items():
            print(f"  {kd:<24} {st['mean_mm']:8.4f} {st['p95_mm']:8.4f} {st['max_mm']:8.4f}")
    print(f"  total {rep['time_s']:.1f} s")
    print(f"wrote {args.output}" + (f" and {args.urdf}" if args.urdf else ""))
    return 0


def _report_dropped(poses, keep):
    dropped = [p for p, k in zip(poses, keep) if not k]
    if dropped:
        print(f"warning: {len(dropped)} target(s) unreachable, left out of the output: pose "
              + ", ".join(map(str, dropped[:20])) + (" ..." if len(dropped) > 20 else ""), file=sys.stderr)


def _core_status(name):

    return getattr(core.CompStatus, name)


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

    p = sub.add_parser("simulate", help="plan poses, measure them on a twin, write a measurement CSV")
    _add_cell_args(p)
    p.add_argument("--poses", type=int, default=150)
    p.add_argument("--dropout", type=float, default=0.0, help="fraction of poses the tracker misses")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("fit", help="fit an error model from a measurement CSV (no URDF needed)")
    p.add_argument("data")
    p.add_argument("-o", "--output", required=True, metavar="MODEL")
    p.add_argument("--inputs", choices=["xyz", "joints"], default="xyz")
    p.add_argument("--hidden", type=lambda v: v if v == "auto" else int(v), default="auto")
    p.add_argument("--solver", choices=["cod", "ridge"], default="ridge")
    p.add_argument("--seed", type=int, default=0)
    _add_cell_args(p, twin=False, box=False)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_fit)

    p = sub.add_parser("evaluate", help="error before (|e|) and after (|e - e_hat|) a model on a measurement CSV")
    p.add_argument("model", help="an error model (elmcal fit) or a calibration file (elmcal calibrate)")
    p.add_argument("data")
    p.add_argument("--reregister", type=int, default=0, metavar="N",
                   help="calibration files: register the tracker anew on N poses spread over the file, "
                        "evaluate on the others")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("compensate", help="compensated commands for the targets of a CSV (x_mm,y_mm,z_mm)")
    _add_compensation_args(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_compensate)

    p = sub.add_parser("validate", help="the Krypton protocol on a twin: identify, then validate closed loop")
    _add_cell_args(p)
    p.add_argument("--poses", type=int, default=150, help="programmed identification poses")
    p.add_argument("--validation", type=int, default=50)
    p.add_argument("--dropout", type=float, default=0.25, help="fraction of poses the camera misses")
    p.add_argument("--inputs", choices=["xyz", "joints"], default="xyz")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--model", help="where to keep the identified model (default: a temporary folder)")
    p.add_argument("--plots", metavar="DIR", help="write the pre/post plot here")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("iso9283", help="ISO 9283 AP and RP on a twin, before and (with --model) after")
    _add_cell_args(p)
    p.add_argument("--model")
    p.add_argument("--cycles", type=int, default=30)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_iso9283)

    p = sub.add_parser("export-pdl", help="a PDL2 program with the compensated POS/JNTP arrays (C5G)")
    _add_compensation_args(p)
    p.add_argument("--name", default="elmcal_compensated")
    p.set_defaults(func=cmd_export_pdl)

    p = sub.add_parser("convert", help="convert a foreign measurement file to the elmcal CSV")
    p.add_argument("--from", dest="source", required=True, help="source format: ipa")
    p.add_argument("file")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=cmd_convert)

    p = sub.add_parser("calibrate", help="registration, kinematic identification and learned residuals; "
                                         "model chosen by cross-validation")
    p.add_argument("data", help="measurement CSV with j*_deg and mx_mm,my_mm,mz_mm (tracker frame is fine)")
    p.add_argument("--robot", required=True, help="preset name or URDF path")
    p.add_argument("-o", "--output", required=True, metavar="CALIBRATION.json")
    p.add_argument("--urdf", metavar="FILE", help="also write the calibrated URDF here")
    p.add_argument("--holdout-every", type=int, default=4, help="hold out every Nth pose for the report (0: none)")
    folds = core.CalibrateOptions().folds  # the C++ default
    p.add_argument("--cv", type=int, default=folds, help=f"folds of the cross-validation (default {folds})")
    p.add_argument("--candidates", help="comma-separated subset of " + ",".join(core.calibration_candidates())
                   + " (default: all)")
    p.add_argument("--tool-start", type=_triple("--tool-start"), default=(0.0, 0.0, 0.0), metavar="X,Y,Z",
                   help="start value of the measured point in the flange frame [mm]")
    p.add_argument("--robust", action="store_true", help="Huber loss (0.3 mm) against outliers")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_calibrate)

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
