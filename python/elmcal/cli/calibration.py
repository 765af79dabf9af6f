"""`convert`, `calibrate`: real measurements to a calibration file."""
from __future__ import annotations


from .. import InputError, load_robot
from ._args import _progress, emit

def cmd_convert(args) -> int:
    from .. import ipa

    if args.source != "ipa":
        raise InputError(f"--from: unknown source format '{args.source}' (known: ipa)")
    n = ipa.convert(args.file, args.output)
    print(f"wrote {args.output}: {n} poses (measured points in the tracker frame: register with elmcal calibrate)")
    return 0


def cmd_calibrate(args) -> int:
    from .. import calibration as C
    from .. import measurements as M
    from ..io import write_text_atomic

    robot = load_robot(args.robot)
    kinds = tuple(args.candidates.split(",")) if args.candidates else C.CANDIDATES
    cal, rep = C.calibrate_with_holdout(robot, M.read(args.data), args.data, args.holdout_every, args.tool_start,
                                        kinds, args.cv, args.robust, args.seed, progress=_progress(args))
    C.save_with_report(args.output, cal, rep, args.data)
    if args.urdf:
        write_text_atomic(args.urdf, C.calibrated_urdf(robot, cal))
    if args.json:
        emit(rep)
        return 0
    print(_calibration_text(robot.name, rep, args))
    print(f"wrote {args.output}" + (f" and {args.urdf}" if args.urdf else ""))
    return 0


def _calibration_text(robot_name, rep, args) -> str:
    """The report of `calibrate` as the terminal shows it."""
    lines = [f"calibration of '{robot_name}' on {rep['n']} poses ({rep['n_holdout']} held out, every "
             f"{args.holdout_every}th); {rep['k']}-fold CV on the training poses [mm]:",
             f"  {'model':<24} {'mean':>8} {'p95':>8} {'max':>8} {'fit [s]':>8}"]
    for kd, st in rep["cv"].items():
        mark = "  <- chosen" if kd == rep["chosen"] else ""
        lines.append(f"  {kd:<24} {st['mean_mm']:8.4f} {st['p95_mm']:8.4f} {st['max_mm']:8.4f} {st['time_s']:8.2f}{mark}")
    lines.append(f"  chosen '{rep['chosen']}': {rep['reason']}")
    ident = rep.get("identification")
    if ident:
        dropped = [p["name"] for p in ident["params"] if not p["identified"]]
        lines.append(f"  identification: {ident['rank']} parameters identified, {len(dropped)} not identifiable "
                     f"(in the file, each with its reason); observability index {ident['observability_index']:.3g}, "
                     f"condition {ident['condition_number']:.3g}; RMS {ident['rms_start_mm']:.4f} -> "
                     f"{ident['rms_final_mm']:.4f} mm; {ident['outliers']} outlier(s); {ident['time_s']:.2f} s")
    jh = rep.get("joint_harmonics")
    if jh:
        lines.append(f"  joint harmonics: K = {jh['harmonics']} on joints {jh['joints']}, alpha {jh['alpha']:g}; "
                     f"CV RMS {jh['cv_rms_none_mm']:.4f} -> {jh['cv_rms_mm']:.4f} mm; {jh['time_s']:.2f} s")
    if rep["holdout"]:
        lines.append("  held-out poses [mm]:")
        for kd, st in rep["holdout"].items():
            lines.append(f"  {kd:<24} {st['mean_mm']:8.4f} {st['p95_mm']:8.4f} {st['max_mm']:8.4f}")
    lines.append(f"  total {rep['time_s']:.1f} s")
    return "\n".join(lines)
