"""`simulate`, `fit`, `evaluate`, `compensate`, `validate`, `iso9283`, `export`, `export-pdl`: the workflow
commands, thin adapters over elmcal.workflow and elmcal.calibration."""
from __future__ import annotations

import json
import sys

import numpy as np

from elmcal import InputError
from elmcal.control import comau, compensation, pdl2
from elmcal.calibration import error_models, stats
from elmcal.twin import simulation, validation
from elmcal.cli._args import (_add_cell_args, _add_compensation_args, _cell, _print_stats, _report_dropped, _twin, add_force,
                              add_output_flags, add_reregister, add_seed, emit, fraction, hidden_arg, int_in, progress)


def register(sub) -> None:
    """The parsers of simulate, fit, evaluate, compensate, validate, iso9283, export and export-pdl."""
    _register_twin(sub)
    _register_models(sub)


def _register_twin(sub) -> None:
    """simulate, validate, iso9283: the commands that run a twin."""
    p = sub.add_parser("simulate", help="plan poses, measure them on a twin, write a measurement CSV",
                       description="Random target positions in the measurement volume (--box), nominal IK in the "
                                   "cell's frame and configuration, measured on a twin (the simulated real robot "
                                   "and tracker): a measurement CSV as a calibration would record it.")
    _add_cell_args(p)
    p.add_argument("--poses", type=int_in(1, 10**7, "--poses"), default=150,
                   help="programmed poses; unreachable ones and drop-outs are left out (default 150)")
    p.add_argument("--dropout", type=fraction("--dropout"), default=0.0,
                   help="fraction of the poses the tracker misses, 0..1 (default 0)")
    add_seed(p, "target positions and drop-outs")
    p.add_argument("-o", "--output", required=True, metavar="CSV", help="the measurement CSV to write")
    add_output_flags(p, quiet=True)
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("validate", help="the Krypton protocol on a twin: identify, then validate in closed loop",
                       description="Program --poses poses on a twin, identify an error model on the measured ones, "
                                   "then measure --validation other poses with nominal and with compensated "
                                   "commands (pre/post) [mm].")
    _add_cell_args(p)
    p.add_argument("--poses", type=int_in(1, 10**7, "--poses"), default=150,
                   help="programmed identification poses (default 150)")
    p.add_argument("--validation", type=int_in(1, 10**6, "--validation"), default=50,
                   help="validation poses, other than the identification ones (default 50)")
    p.add_argument("--dropout", type=fraction("--dropout"), default=0.25,
                   help="fraction of the identification poses the camera misses, 0..1 (default 0.25)")
    p.add_argument("--inputs", choices=["xyz", "joints"], default="xyz",
                   help="model inputs: commanded position [mm] or joints [deg] (default xyz)")
    add_seed(p, "poses and drop-outs")
    p.add_argument("--model", metavar="CALIBRATION.json",
                   help="keep the identified model here (default: not kept)")
    p.add_argument("--plots", metavar="DIR", help="write the pre/post plot (PNG) into this folder (default: none)")
    add_output_flags(p, quiet=True)
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("iso9283", help="ISO 9283 pose accuracy AP and repeatability RP on a twin",
                       description="The ISO 9283 cube (5 poses P1..P5) in the measurement volume, --cycles cycles "
                                   "on a twin: AP and RP [mm] before and, with --model, after compensation.")
    _add_cell_args(p)
    p.add_argument("--model", metavar="CALIBRATION.json", help="also measure with the commands compensated by this "
                   "calibration (default: before only)")
    p.add_argument("--cycles", type=int_in(2, 10**5, "--cycles"), default=30,
                   help="cycles through P1..P5 (ISO 9283: 30); default 30")
    add_output_flags(p)
    p.set_defaults(func=cmd_iso9283)


def _register_models(sub) -> None:
    """fit, evaluate, compensate, export, export-pdl: the commands that make or use a calibration."""
    p = sub.add_parser("fit", help="fit an error model (ELM) from a measurement CSV in the user frame",
                       description="Learn the position error e = measured - commanded [mm] as a function of the "
                                   "commanded position (or joints) with an ELM; no URDF needed. The measured "
                                   "points must be in the user frame: for tracker-frame files use calibrate.")
    p.add_argument("data", help="measurement CSV with x_mm,y_mm,z_mm (or j*_deg) and mx_mm,my_mm,mz_mm")
    p.add_argument("-o", "--output", required=True, metavar="CALIBRATION.json", help="the calibration file to write")
    p.add_argument("--inputs", choices=["xyz", "joints"], default="xyz",
                   help="model inputs: the commanded position [mm] or the joints [deg] (default xyz)")
    p.add_argument("--hidden", type=hidden_arg("--hidden"), default="auto",
                   help="hidden neurons, or 'auto': size and ridge alpha chosen by leave-one-out (default auto)")
    p.add_argument("--solver", choices=["cod", "ridge"], default="ridge",
                   help="output weights: ridge or cod (Moore-Penrose, the thesis's pinv); default ridge")
    add_seed(p, "random hidden weights")
    _add_cell_args(p, twin=False, box=False,
                   robot_help="the nominal robot: preset name (ns12-185, ur10, wam7) or URDF path; its FK of the "
                              "file's joints must agree with the file's nominal points (1 mm mean). Default: none, "
                              "an error model relative to the file's own nominal points (evaluate and report use "
                              "them; compensate and export need a robot)")
    add_force(p)
    add_output_flags(p, quiet=True)
    p.set_defaults(func=cmd_fit)

    p = sub.add_parser("evaluate", help="a calibration's error on a measurement CSV: as measured, nominal "
                       "(registered), calibrated",
                       description="Position error [mm] of a measurement CSV as measured (measured - commanded, "
                                   "where the file's points share a frame), of the nominal robot registered on it "
                                   "(nominal (registered): kinematics alone) and calibrated (the calibration's "
                                   "prediction). A file measured in another tracker set-up needs --reregister N.")
    p.add_argument("model", help="a calibration file (elmcal calibrate or fit), or an elmcal-model file")
    p.add_argument("data", help="measurement CSV with j*_deg (or x_mm,y_mm,z_mm) and mx_mm,my_mm,mz_mm")
    add_reregister(p, "evaluate on")
    add_force(p)
    add_output_flags(p)
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("compensate", help="compensated commands for the targets of a CSV",
                       description="For each target, the command that lands the real robot on it: command = "
                                   "target - e_hat(command), solved by fixed point (the C++ Compensator).")
    _add_compensation_args(p)
    p.add_argument("-o", "--output", required=True, metavar="CSV", help="the CSV of commands to write "
                   "(x_mm,y_mm,z_mm, joints j*_deg)")
    add_output_flags(p)
    p.set_defaults(func=cmd_compensate)

    p = sub.add_parser("export", help="a program for the robot at hand with the compensated targets (URScript, "
                       "PDL2 or a joint CSV)",
                       description="Compensate the targets (as compensate) and write the program the robot's "
                                   "controller runs: URScript (movej over the compensated joints) for a Universal "
                                   "Robots arm, PDL2 (POSITION and JOINTPOS arrays with $UFRAME) for a Comau, the "
                                   "commands CSV for the rest. --format chooses another.")
    _add_compensation_args(p)
    p.add_argument("-o", "--output", required=True, metavar="PROGRAM", help="the program to write")
    p.add_argument("--format", choices=["auto", "urscript", "pdl2", "csv"], default="auto",
                   help="the program's format (default auto: by the robot -- ur* URScript, Comau PDL2, else csv)")
    p.add_argument("--name", default="elmcal_compensated", help="the program's name (default elmcal_compensated)")
    add_output_flags(p)
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("export-pdl", help="a PDL2 program with the compensated POS/JNTP arrays (Comau C5G; "
                       "export chooses by the robot)",
                       description="Compensate the targets (as compensate) and write a PDL2 program holding them "
                                   "as POSITION and JOINTPOS arrays, with $UFRAME, for a Comau controller "
                                   "(export --format pdl2 for another robot).")
    _add_compensation_args(p)
    p.add_argument("-o", "--output", required=True, metavar="PROGRAM.pdl", help="the PDL2 program to write")
    p.add_argument("--name", default="elmcal_compensated", help="the PDL2 program name (default elmcal_compensated)")
    add_output_flags(p)
    p.set_defaults(func=cmd_export, format="pdl2", format_asked=False)


def cmd_simulate(args) -> int:
    from elmcal.data import measurements as M

    cell = _cell(args)
    twin = _twin(args, cell)
    with progress(args, "simulate") as show:
        d = simulation.simulate(cell, twin, args.poses, args.box, seed=args.seed, dropout=args.dropout, progress=show)
    M.write(args.output, joints=d["joints"], joint_units=d["joint_units"], xyz_mm=d["xyz_mm"], orientation_deg=d["orientation_deg"],
            measured_mm=d["measured_mm"],
            comments=[f"elmcal simulate: robot {args.robot}, twin {args.twin} (seed {args.twin_seed}), "
                      f"uframe {','.join(f'{v:g}' for v in args.uframe)}, cnfg '{args.cnfg}'",
                      f"programmed {d['n_programmed']}, unreachable {d['n_unreachable']}, dropped {d['n_dropped']}"])
    summary = {"n": int(len(d["xyz_mm"])), "n_programmed": d["n_programmed"], "n_unreachable": d["n_unreachable"],
               "n_dropped": d["n_dropped"], "output": args.output}
    if args.json:
        emit(summary)
    else:
        print(f"wrote {args.output}: {summary['n']} poses ({d['n_unreachable']} unreachable, "
              f"{d['n_dropped']} dropped of {d['n_programmed']} programmed)")
    return 0


def cmd_fit(args) -> int:
    import warnings

    from elmcal.data import measurements as M

    cell = _cell(args)
    data, notes = error_models.screen(M.read(args.data), args.data, cell, args.force)  # tracker-frame files first
    E = error_models.errors_mm(data, args.data)
    fk_mm = error_models.check_robot_matches(cell, data, args.data) if cell is not None else None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with progress(args, "fit") as show:
            est, X, names = error_models.fit(data, inputs=args.inputs, hidden=args.hidden, solver=args.solver,
                                             seed=args.seed, path=args.data, progress=show)
    error_models.save_fit(args.output, est, X, names, cell)
    res = {"n": int(len(X)), "inputs": names, "hidden": int(est.hidden_), "alpha": float(est.alpha_),
           "train": stats.error_stats(E - est.predict(X)), "before": stats.error_stats(E),
           "robot": cell.robot.name if cell is not None else None, "train_time_s": est.fit_report_.train_time_s,
           "output": args.output, "warnings": notes + [str(w.message) for w in caught]}
    if fk_mm is not None:
        res["robot_fk_vs_nominal_mm"] = fk_mm
    if est.selection_ is not None:
        res["loo_rmse_mm"] = float(est.selection_.loo_rmse)
    if args.json:
        emit(res)
        return 0
    for w in res["warnings"]:
        print(f"warning: {w}", file=sys.stderr)
    print(f"fitted {args.inputs} -> (dx, dy, dz) on {res['n']} poses: {res['hidden']} neurons, alpha {res['alpha']:.1e}"
          + (f", LOO RMSE {res['loo_rmse_mm']:.4f} mm per axis" if "loo_rmse_mm" in res else ""))
    if cell is None:
        print("  no --robot: an error model relative to the file's nominal points (evaluate and report use them; "
              "compensate and export need --robot)")
    elif fk_mm is not None:
        print(f"  robot '{cell.robot.name}': its FK of the file's joints agrees with the nominal points to "
              f"{fk_mm:.4f} mm (mean)")
    _print_stats("as measured", res["before"], 22, "measured - the commanded points")
    _print_stats("calibrated (fit)", res["train"], 22, "on the poses it was fitted on")
    print(f"wrote {args.output}")
    return 0


def cmd_evaluate(args) -> int:
    from elmcal.calibration import evaluation as E
    from elmcal.data import measurements as M

    res = E.evaluate_any(args.model, M.read(args.data), args.data, args.reregister, force=args.force)
    if args.json:
        emit(res)
        return 0
    if "reregistered_on" in res:
        print(f"{args.data}: re-registered on {res['reregistered_on']} poses spread over the file, evaluated on "
              f"the other {res['n']}")
    print(f"{args.data}: {res['n']} poses; model '{res.get('kind', 'elmcal-model')}'"
          + (f" of '{res['robot']}'" if res.get("robot") else " (no robot: relative to the file's nominal points)"
             if res.get("frame") == "file" else ""))
    # three words, one meaning each (the JSON's "before" is the one "before_is" names)
    as_measured = res.get("as_measured", res["before"] if res["before_is"].startswith("as measured") else None)
    nominal = res["before"] if res["before_is"].startswith("the nominal robot registered") else \
        res.get("nominal_registered")  # a calibration's own baseline first: registered as the calibrated model was
    if as_measured is not None:
        _print_stats("as measured", as_measured, 22, "measured - the commanded points")
    if nominal is not None:
        _print_stats("nominal (registered)", nominal, 22, "the nominal robot registered on the data: kinematics alone")
    _print_stats("calibrated", res["after"], 22, f"'{res.get('kind', 'elmcal-model')}'")
    for pt in res.get("points", []):
        _print_stats(f"  point {pt['point']}", pt, 22, "calibrated chain: the joint errors are point 1's")
    if "orientation" in res:
        o = res["orientation"]
        print(f"  {'orientation':<22} mean {o['mean_deg']:.4f}  rms {o['rms_deg']:.4f}  p95 {o['p95_deg']:.4f}  "
              f"max {o['max_deg']:.4f} deg  (calibrated chain; the probe's orientation on the tool from "
              f"{o['tool_orientation_from']})")
    cov = res.get("coverage")
    if cov is not None:
        per = ", ".join(f"{j} {f * 100:.0f} %" for j, f in cov["joints"].items())
        line = f"  coverage: every joint series applies on {cov['series_covered_fraction'] * 100:.0f} % of the poses"
        line += f" ({per})" if per else ""
        if "residual_in_domain_fraction" in cov:
            line += f"; learned residual inside its domain on {cov['residual_in_domain_fraction'] * 100:.0f} %"
        print(line + "; outside, that part is left out (with its correction)")
    return 0


def _calibration(args):
    """The calibration with the cell options given."""
    return compensation.load_for_cell(args.model, args.robot, args.uframe, args.cnfg, args.orientation)


def _compensated(args, cal=None):
    """The calibration (`cal`, else loaded with the cell options given), the targets file and its compensation."""
    from elmcal.data import measurements as M

    cal = cal if cal is not None else _calibration(args)
    data = M.read(args.targets)
    return data, cal, compensation.compensate_data(cal, data, args.targets, args.max_correction, args.policy)


def _target_hints(data, cal, out, args) -> None:
    """The hints a compensation owes its user: clamped targets with the correction they needed, and
    targets without joints on an arm of more than six joints (a redundant arm's seed decides its pose)."""
    clamped = [i for i, st in enumerate(out["status"]) if st == "clamped"]
    if clamped:
        need = np.linalg.norm(out["predicted_error_mm"][clamped], axis=1)
        print(f"warning: {len(clamped)} target(s) clamped at {args.max_correction:g} mm: they needed up to {need.max():.3g} mm (pose "
              + ", ".join(str(data["pose"][i]) for i in clamped[:10]) + (" ..." if len(clamped) > 10 else "")
              + "); --max-correction MM raises the bound where the calibration is trusted that far", file=sys.stderr)
    if cal.dof > 6 and data.get("joints") is None:
        print(f"warning: a {cal.dof}-joint arm and targets without joints: each starts from the calibration's nearest "
              "measured configuration (then the last command), which decides the arm's pose; give the program's "
              "joints (j1_deg..) as seeds to keep its configuration", file=sys.stderr)


def cmd_compensate(args) -> int:
    from elmcal.data import measurements as M

    data, cal, out = _compensated(args)
    _target_hints(data, cal, out, args)
    ok, counts = out["executable"], out["status_counts"]
    _report_dropped(data["pose"], ok)
    if not ok.any():
        raise InputError(f"{args.targets}: no target could be compensated ({counts}); nothing written")
    frame = "measurement frame" if cal.cell.targets_in_measurement_frame else "user frame"
    M.write_commands(args.output, pose=data["pose"], status=out["status"], joints=out["joints"],
                     joint_units=out["joint_units"],
                     xyz_mm=out["xyz_mm"], orientation_deg=out["orientation_deg"], outside=out["outside"],
                     comments=[f"elmcal compensate: calibration {args.model} ({cal.kind}); targets {args.targets} in "
                               f"the {frame}; x_mm.. e*_deg are the nominal controller's commanded TCP pose there",
                               "a row whose status is not ok, clamped or outside_domain carries no joints; "
                               "outside: the calibration's parts that fell back to the stage they build on there",
                               "status: " + json.dumps(counts)])
    xyz = data["xyz_mm"]
    if args.json:
        emit({"n": int(len(xyz)), "status": counts, "output": args.output,
              "max_correction_mm": float(np.linalg.norm(out["xyz_mm"][ok] - xyz[ok], axis=1).max())})
    else:
        print(f"wrote {args.output}: {int(ok.sum())} commands of {len(xyz)} targets; status {counts}")
    return 0


def cmd_validate(args) -> int:
    import os
    import tempfile


    cell = _cell(args)
    twin = _twin(args, cell)
    with tempfile.TemporaryDirectory(prefix="elmcal-validate-") as tmp, progress(args, "validate") as show:
        model = args.model or os.path.join(tmp, "model.json")
        res = validation.krypton_validate(cell, twin, model, n_programmed=args.poses, n_validation=args.validation,
                                 box_mm=args.box, inputs=args.inputs, dropout=args.dropout,
                                 seed=args.seed, progress=show)
    if not args.model:
        res["model"] = None  # not kept
    plot = None
    if args.plots:
        from elmcal.report import plots as P

        plot = P.validation_plot(res, f"{args.plots}/validation_{args.twin if args.twin in ('thesis', 'realistic') else 'twin'}.png",
                                 f"Krypton protocol on twin '{args.twin}': {res['n_identification']} identification, "
                                 f"{res['n_validation']} validation poses ({args.inputs} model)")
    res = {k: v for k, v in res.items() if not k.startswith("_")}
    if plot:
        res["plot"] = plot
    if args.json:
        emit(res)
        return 0
    print(f"Krypton protocol on twin '{args.twin}': {res['n_programmed']} programmed, {res['n_dropped']} dropped, "
          f"{res['n_unreachable']} unreachable -> identification on {res['n_identification']}, validation on "
          f"{res['n_validation']} other poses ({args.inputs} model, {res['hidden']} neurons)")
    _print_stats("pre", res["pre"])
    _print_stats("post", res["post"])
    print(f"  mean error {res['pre']['mean_mm'] / res['post']['mean_mm']:.0f}x smaller; compensation status "
          f"{res['compensation_status']}; model " + (res["model"] or "not kept (--model FILE keeps it)"))
    if plot:
        print(f"  wrote {plot}")
    return 0


def cmd_iso9283(args) -> int:

    cell = _cell(args)
    twin = _twin(args, cell)
    box = args.box
    before = validation.iso9283(cell, twin, None, args.cycles, box)
    res = {"before": before}
    if args.model:
        res["after"] = validation.iso9283(cell, twin, compensation.compensator(args.model, cell), args.cycles, box)
    if args.json:
        emit(res)
        return 0
    print(f"ISO 9283 on twin '{args.twin}': 5 poses, {args.cycles} cycles")
    for k, r in res.items():
        print(f"  {k:<7} " + "  ".join(f"{p['pose']}: AP {p['AP_mm']:.4f} RP {p['RP_mm']:.4f}" for p in r["poses"]))
        print(f"          max AP {r['AP_max_mm']:.4f} mm, max RP {r['RP_max_mm']:.4f} mm")
    return 0


def cmd_export(args) -> int:
    from elmcal.data import measurements as M
    from elmcal.control import programs

    asked = getattr(args, "format_asked", args.format != "auto")
    cal = _calibration(args)
    robot = cal.nominal.name
    fmt = programs.choose_format(robot, args.format)
    programs.require_format(robot, fmt, asked, args.command,  # before the work: PDL2 for a UR5 is asked for
                            "--format" if args.command == "export" else "'elmcal export' with --format")
    data, cal, out = _compensated(args, cal)
    _target_hints(data, cal, out, args)
    counts = out["status_counts"]
    bad = ~out["executable"]
    if bad.any():
        raise InputError(f"{args.targets}: {int(bad.sum())} target(s) could not be compensated ({counts}); nothing written")
    outside = [p for p, st in zip(data["pose"], out["status"]) if st == "outside_domain"]
    if outside:
        print(f"warning: {len(outside)} target(s) outside the calibration's domain, compensated without its learned "
              "parts (--policy clamp holds them at the edge): pose " + ", ".join(map(str, outside[:20]))
              + (" ..." if len(outside) > 20 else ""), file=sys.stderr)
    if fmt == "pdl2":
        if args.uframe is not None:  # $UFRAME as the user wrote it
            uf = args.uframe
        else:
            uf = [round(float(v), 6) + 0.0 for v in comau.transform_to_pos(cal.T_base_targets)]
            if abs(uf[4]) < 1e-9:  # a turn about z alone: written as the last angle, like the thesis's POS(0,0,0,0,0,30,'')
                uf[3], uf[5] = 0.0, round(uf[3] + uf[5], 6) + 0.0
        pdl2.export_pdl(args.output, args.name, out["xyz_mm"], np.degrees(out["joints"]), out["orientation_deg"],
                        cal.cell.cnfg, uf)
        what = "compensated POS and JNTP (PDL2)"
    elif fmt == "urscript":
        programs.write_urscript(args.output, args.name, np.degrees(out["joints"]), "compensated",
                                comments=[f"elmcal export: robot {robot}, calibration {args.model}"])
        what = "compensated joints (URScript movej)"
    else:
        M.write_commands(args.output, pose=data["pose"], status=out["status"], joints=out["joints"],
                     joint_units=out["joint_units"],
                         xyz_mm=out["xyz_mm"], orientation_deg=out["orientation_deg"])
        what = "compensated commands (joint CSV)"
    if args.json:
        emit({"n": int(len(out["xyz_mm"])), "status": counts, "output": args.output, "program": args.name,
              "format": fmt})
        return 0
    print(f"wrote {args.output}: {len(out['xyz_mm'])} {what}")
    return 0
