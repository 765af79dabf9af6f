"""`convert`, `calibrate`: real measurements to a calibration file."""
from __future__ import annotations

import sys

from elmcal import InputError, core, load_robot
from elmcal.data import rigid_body
from elmcal.cli._args import (_triple, add_chain_args, add_force, add_output_flags, add_reregister, add_seed, emit, float_in, int_in,
                              progress)


def _calibrate_parser(sub) -> None:
    """The parser of calibrate."""
    p = sub.add_parser("calibrate", help="registration, kinematic identification, joint harmonics and learned "
                                         "residuals; the model chosen by cross-validation",
                       description="Calibrate a robot from real measurements (joints and tracker points): every "
                                   "candidate model is scored by the same k-fold CV, the best is fitted on all the "
                                   "training poses and written as a calibration file; every --holdout-every-th "
                                   "pose is kept out for an honest report [mm].")
    p.add_argument("data", help="measurement CSV with j*_deg and mx_mm,my_mm,mz_mm (the tracker frame is fine)")
    p.add_argument("--robot", required=True, help="preset name (ns12-185, ur10) or URDF path of the nominal robot")
    add_chain_args(p)
    p.add_argument("-o", "--output", required=True, metavar="CALIBRATION.json", help="the calibration file to write")
    p.add_argument("--urdf", metavar="FILE", help="also write the calibrated URDF here: the kinematic candidate "
                   "identified alone (the best a URDF can hold; its held-out error is printed beside the chosen model's)")
    p.add_argument("--holdout-every", type=int_in(0, 10**6, "--holdout-every"), default=4, metavar="N",
                   help="hold out every Nth pose for the report, fitted on none (default 4; 0: none)")
    folds = core.CalibrateOptions().folds  # the C++ default
    p.add_argument("--cv", type=int_in(2, 1000, "--cv"), default=folds, metavar="K",
                   help=f"folds of the cross-validation that chooses the model (default {folds})")
    p.add_argument("--candidates", help="comma-separated subset of " + ",".join(core.calibration_candidates())
                   + " (default: all)")
    p.add_argument("--tool-start", type=_triple("--tool-start", 1e4, "x,y,z [mm]"), default=(0.0, 0.0, 0.0), metavar="X,Y,Z",
                   help="a hint of where the measured point (reflector) sits in the flange frame [mm]: the "
                        "registration also starts from the flange, a linear estimate and 100 mm out along each "
                        "flange axis, and keeps the best (default 0,0,0)")
    p.add_argument("--robust", action="store_true", help="Huber loss (0.3 mm) against outliers (default: least "
                   "squares)")
    p.add_argument("--measured-orientation", choices=["auto", "use", "ignore"], default="auto",
                   help="the measured orientation (mrx_deg..) a 6-D file gives: 'auto' fits it when it lowers the "
                        "kinematic stage's CV error of the point (default), 'use' always, 'ignore' never")
    p.add_argument("--point-std-mm", type=float_in(1e-6, 1e3, "--point-std-mm"), metavar="MM",
                   help="the measured points' standard deviation where the file states none (std_mm): with "
                        "--orientation-std-deg it weighs the orientation (default: the file's median, else "
                        f"{rigid_body.DEFAULT_POINT_STD_MM:g} mm)")
    p.add_argument("--orientation-std-deg", type=float_in(1e-7, 10.0, "--orientation-std-deg"), metavar="DEG",
                   help="the measured orientation's standard deviation where the file states none (std_deg; default: "
                        f"the file's median, else {rigid_body.DEFAULT_ORIENTATION_STD_DEG:g} deg)")
    add_seed(p, "CV folds and learned residuals")
    add_force(p)
    p.add_argument("--report", metavar="DIR", help="also write the calibration report (HTML and PNGs) into this "
                   "folder (default: none; see elmcal report)")
    add_output_flags(p, quiet=True)
    p.set_defaults(func=cmd_calibrate)


def register(sub) -> None:
    """The parsers of convert and calibrate."""
    p = sub.add_parser("convert", help="convert a foreign measurement file to the elmcal measurement CSV",
                       description="Read a measurement file of another tool or layout and write it as an elmcal "
                                   "measurement CSV (joints [deg], commanded point [mm], measured point [mm]).")
    p.add_argument("--from", dest="source", required=True, choices=["ipa", "csv"],
                   help="source format: ipa (the IPA UR10 data set of Landgraf et al., 2021: ';'-separated, "
                        "decimal commas, metres and radians; measured in the tracker frame) or csv (any table, "
                        "mapped by --columns)")
    p.add_argument("file", help="the file to convert")
    p.add_argument("-o", "--output", required=True, metavar="CSV", help="the measurement CSV to write")
    p.add_argument("--columns", metavar="SPEC", help="--from csv: COLUMN=SOURCE[+|-SOURCE][:UNIT],... e.g. "
                   "'j1_deg=q1:rad,...,x_mm=x_t,y_mm=y_t,z_mm=z_t,mx_mm=x_t+x_dif,my_mm=y_t+y_dif,mz_mm=z_t+z_dif' "
                   "(units deg, rad, mm, m, um; a source by header name or as #N, its position); the separator "
                   "(',' ';' tab) and decimal commas are detected")
    p.add_argument("--orientation-convention", choices=list(rigid_body.CONVENTIONS), default=None,
                   help="--from csv: the Euler convention of a measured orientation mapped to mrx_deg,mry_deg,mrz_deg "
                        "(XYZ: intrinsic Rx Ry Rz; xyz: roll-pitch-yaw Rz Ry Rx; ZYZ)")
    p.add_argument("--measured-frame", choices=["tracker", "user"], default=None,
                   help="--from csv: the measured points' frame: tracker (registered by elmcal calibrate) or "
                        "user (the commanded points' frame) (default: user when x_mm,y_mm,z_mm are mapped, "
                        "else tracker)")
    add_output_flags(p)
    p.set_defaults(func=cmd_convert)

    _calibrate_parser(sub)

    p = sub.add_parser("report", help="the calibration report (one self-contained HTML page and PNGs) on a "
                                      "validation set",
                       description="Write the report a calibration engineer hands over: errors before and after "
                                   "on a validation set (histograms, per pose, per axis, over the workspace), the CV "
                                   "table, the identified parameters with standard errors and correlations, the "
                                   "joint-error curves, domain coverage, ISO 9283 AP/RP on repeated poses, and the "
                                   "data, robot, tool and software it came from.")
    p.add_argument("model", help="a calibration file (elmcal calibrate or fit)")
    p.add_argument("data", help="the validation measurement CSV (the same set-up, or give --reregister)")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="the folder to write report.html and the "
                   "PNGs into (created if missing)")
    add_reregister(p, "report on")
    add_force(p)
    p.add_argument("--title", help="the page title (default: 'Calibration report: ROBOT (MODEL)')")
    add_output_flags(p)
    p.set_defaults(func=cmd_report)

def cmd_convert(args) -> int:
    from elmcal.data import csv_import, ipa

    if args.source == "csv":
        if not args.columns:
            raise InputError("--from csv needs --columns SPEC (which source column is which elmcal column)")
        n, frame = csv_import.convert(args.file, args.output, args.columns, args.measured_frame,
                                      args.orientation_convention)
    else:
        if args.columns or args.measured_frame:
            raise InputError("--columns and --measured-frame apply to --from csv (the IPA layout is fixed)")
        n, frame = ipa.convert(args.file, args.output), "tracker"
    if args.json:
        emit({"n": int(n), "output": args.output, "measured_frame": frame})
        return 0
    print(f"wrote {args.output}: {n} poses" + (" (measured points in the tracker frame: register with elmcal "
                                               "calibrate)" if frame == "tracker" else " (measured points in the "
                                               "user frame)"))
    return 0


def cmd_calibrate(args) -> int:
    from elmcal import calibration as C
    from elmcal.data import measurements as M
    from elmcal.io import write_text_atomic

    robot = load_robot(args.robot)
    if args.report:
        _report_dir(args.report)  # before the work: a bad folder is refused first
    kinds = tuple(args.candidates.split(",")) if args.candidates else C.CANDIDATES
    with progress(args, "calibrate") as show:
        cal, rep, data, kin = C.calibrate_data(robot, M.read(args.data), args.data, args.holdout_every, args.tool_start,
                                               kinds, args.cv, args.robust, args.seed, progress=show, force=args.force,
                                               orientation=args.measured_orientation,
                                               point_std_mm=args.point_std_mm, orientation_std_deg=args.orientation_std_deg)
    for note in rep["screening"]["notes"]:
        print(f"warning: {note}", file=sys.stderr)
    if args.report:  # from the calibration in memory: nothing written is read back
        rep["report"] = _write_report(args, data, cal)
    cal.save(args.output)  # the core writes the whole file, its report included
    if args.urdf:
        write_text_atomic(args.urdf, core.calibrated_urdf(kin or cal, _urdf_note(rep, args, kin)))
    if args.json:
        emit(rep)
        return 0
    print(_calibration_text(robot.name, rep, args, cal))
    print(_ranges_text(robot, data["joints"]))
    if args.urdf:
        print(f"  the URDF: {_urdf_note(rep, args, kin).split(': ', 1)[1]}")
    print(f"wrote {args.output}" + (f" and {args.urdf}" if args.urdf else "")
          + (f"; report {rep['report']}" if args.report else ""))
    return 0


def _urdf_note(rep, args, kin) -> str:
    """What the calibrated URDF is, for its comment and the terminal."""
    held = rep.get("holdout") or {}
    fig = lambda k: f"{held[k]['mean_mm']:.4f} mm" if k in held else "not measured"
    what = "kinematic" if kin is not None else rep["chosen"]
    note = (f"elmcal {core.__version__}: the '{what}' calibration of {args.data} (identified alone: the best a URDF "
            f"can hold); held-out mean error {fig(what)}")
    if what != rep["chosen"]:
        note += (f"; the chosen model '{rep['chosen']}' ({fig(rep['chosen'])}) is in {args.output} (a URDF cannot hold "
                 "its joint errors)")
    return note


def _report_dir(path) -> None:
    """Create the report folder (and its parents); a file in the way is a named error."""
    import os

    if os.path.exists(path) and not os.path.isdir(path):
        raise InputError(f"report folder '{path}' is a file")
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot create the report folder '{path}': {e.strerror}") from None


def _write_report(args, data, cal) -> str:
    """calibrate --report: the report of the new calibration on its held-out poses."""
    from elmcal import calibration as C
    from elmcal import report

    n = len(data["measured_mm"])
    mask = C.holdout_mask(n, args.holdout_every)
    held = bool(mask.any())
    title = (f"Calibration report: {args.data}, {int(mask.sum())} held-out poses" if held else
             f"Calibration report: {args.data} (no held-out poses: on the training poses)")
    return report.write(cal, args.data, args.report, mask=mask if held else None, title=title, data=data).html


def cmd_report(args) -> int:
    from elmcal import report

    _report_dir(args.output)
    r = report.write(args.model, args.data, args.output, reregister=args.reregister, title=args.title,
                     force=args.force)
    if args.json:
        emit({"html": r.html, "figures": r.figures, **r.summary})
        return 0
    s = r.summary
    words = [(w, s[k]) for w, k in (("as measured", "as_measured"), ("nominal (registered)", "nominal_registered"))
             if s.get(k)] + [("calibrated", s["after"])]
    print(f"wrote {r.html} and {len(r.figures)} figures: {s['n']} validation poses, mean error "
          + ", ".join(f"{w} {st['mean_mm']:.4f} mm" for w, st in words))
    return 0


def _ranges_text(robot, joints) -> str:
    """The joint ranges the poses measured, each against what the joint can do (its limits, at most
    one turn): a calibration is validated where it was measured, and carried beyond only as far as
    its blocked folds say (joint-series coverage is in the file and in evaluate)."""
    import numpy as np

    from elmcal.data import measurements as M

    units = M.joint_units(robot)
    Q = M.to_file_units(joints, units)
    lo, hi = M.to_file_units(robot.lower_limits, units), M.to_file_units(robot.upper_limits, units)
    parts = []
    for j, name in enumerate(robot.joint_names):
        span = float(Q[:, j].max() - Q[:, j].min())
        turn = 360.0 if robot.joint(j).type != core.JointType.prismatic else np.inf
        can = float(min(hi[j] - lo[j], turn)) if np.isfinite(hi[j] - lo[j]) else turn
        unit = "" if units[j] == "deg" else " mm"
        parts.append(f"{name} {Q[:, j].min():.0f}..{Q[:, j].max():.0f}{unit} ({100.0 * min(span / can, 1.0):.0f} %)")
    rows = ["    " + "   ".join(f"{p:<34}" for p in parts[i:i + 3]).rstrip() for i in range(0, len(parts), 3)]
    unit_text = "deg, mm for a prismatic joint" if "mm" in units else "deg"
    return "\n".join([f"  measured joint ranges [{unit_text}] (share of each joint's range, at most a turn); beyond them "
                      "the calibration extrapolates (evaluate on poses measured there):"] + rows)


def _calibration_text(robot_name, rep, args, cal) -> str:
    """The report of `calibrate` as the terminal shows it."""
    n_blocked = sum(f["blocked"] for f in rep.get("folds", []))
    lines = [f"calibration of '{robot_name}' on {rep['n']} poses ({rep['n_holdout']} held out, every "
             f"{args.holdout_every}th); {rep['k']}-fold CV (interpolation) and {n_blocked} blocked folds "
             "(extrapolation: joint range halves, workspace clusters) on the training poses, mean error [mm]:",
             f"  {'model':<28} {'random':>8} {'blocked':>8} {'p95':>8} {'max':>8} {'fit [s]':>8}"]
    order = {k: i for i, k in enumerate(core.calibration_candidates())}  # by stage, as each builds on the last
    for kd, st in sorted(rep["cv"].items(), key=lambda kv: order.get(kv[0], len(order))):
        mark = "  <- chosen" if kd == rep["chosen"] else ("" if st.get("eligible", True) else "  (not eligible)")
        lines.append(f"  {kd:<28} {st['mean_mm']:8.4f} {st.get('blocked_mean_mm', 0.0):8.4f} {st['p95_mm']:8.4f} "
                     f"{st['max_mm']:8.4f} {st['time_s']:8.2f}{mark}")
    lines.append(f"  chosen '{rep['chosen']}': {rep['reason']}")
    if "tool_point_mm" in rep:
        t, sd = rep["tool_point_mm"], rep["tool_point_std_mm"]
        lines.append(f"  registration: RMS {rep['registration_rms_mm']:.4f} mm; the measured point found on the tip link "
                     f"({t[0]:.3f}, {t[1]:.3f}, {t[2]:.3f}) mm, standard error ({sd[0]:.3f}, {sd[1]:.3f}, {sd[2]:.3f}) mm")
    ident = rep.get("identification")
    if ident:
        dropped = [p.name for p in cal.parameters if not p.identified]
        uses = (f"; the chosen '{rep['chosen']}' uses {sum(p.identified for p in cal.parameters)} of them"
                if rep["chosen"] in ("nominal", "learned") else "")
        lines.append(f"  identification (the kinematic stage): {ident['rank']} parameters identified, {len(dropped)} "
                     f"not identifiable (in the file, each with its reason){uses}; observability index "
                     f"{ident['observability_index']:.3g}, "
                     f"condition {ident['condition_number']:.3g}; RMS {ident['rms_start_mm']:.4f} -> "
                     f"{ident['rms_final_mm']:.4f} mm; {ident['outliers']} outlier(s); {ident['time_s']:.2f} s")
    je = rep.get("joint_errors")
    if je:
        what = je["parts"] + (f", K = {je['harmonics']} on joints {je['joints']}, alpha {je['alpha']:g}"
                              if je["harmonics"] >= 0 else "")
        if "compliance" in je["parts"]:
            what += f", compliance alpha {je['compliance_alpha']:g}"
        lines.append(f"  joint errors: {what}; RMS random/blocked {je['cv_rms_none_mm']:.4f}/{je['blocked_rms_none_mm']:.4f}"
                     f" -> {je['cv_rms_mm']:.4f}/{je['blocked_rms_mm']:.4f} mm; {je['time_s']:.2f} s")
    if rep["holdout"]:
        lines.append("  held-out poses, each candidate calibrated ('nominal': nominal (registered)) [mm]:")
        lines.append(f"  {'model':<28} {'mean':>8} {'p95':>8} {'max':>8}")
        for kd, st in sorted(rep["holdout"].items(), key=lambda kv: order.get(kv[0], len(order))):
            lines.append(f"  {kd:<28} {st['mean_mm']:8.4f} {st['p95_mm']:8.4f} {st['max_mm']:8.4f}")
    lines.append(f"  total {rep['time_s']:.1f} s")
    return "\n".join(lines)
