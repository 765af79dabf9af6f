"""`plan`: which poses to measure for a calibration, and what they promise."""
from __future__ import annotations

import sys

import numpy as np

from elmcal import InputError, core
from elmcal.cli._args import _add_cell_args, _cell, _triple, add_output_flags, add_seed, emit, int_in, plain_number, positive, progress


def register(sub) -> None:
    from elmcal.control.planning import PlanRequest

    d, r = core.PlanOptions(), PlanRequest()  # the C++ defaults, and the plan job's
    p = sub.add_parser("plan", help="choose the poses to measure: observable parameters, covered joint ranges, "
                                    "short travel; the accuracy they promise",
                       description="Choose N poses from a pool (a file of joint configurations, or configurations "
                                   "sampled within the joint limits and --box) that make the kinematic parameters "
                                   "observable (I-optimal on the identification Jacobian: the smallest mean predicted "
                                   "error over the pool) and cover each joint's range for the joint-error series; "
                                   "ordered for short travel. Prints each "
                                   "parameter's predicted standard error and the expected position error for "
                                   "the given tracker noise. Writes the poses as a measurement CSV (measure them, "
                                   "add mx_mm,my_mm,mz_mm, calibrate) and optionally a PDL2 program.")
    _add_cell_args(p, twin=False, box=True)
    n = p.add_mutually_exclusive_group(required=True)
    n.add_argument("--poses", type=int_in(1, 10**6, "--poses"), help="how many poses to plan")
    n.add_argument("--target-mm", type=positive("--target-mm"), metavar="MM",
                   help="plan the fewest poses whose expected position error (RMS, model) reaches this [mm]")
    p.add_argument("--pool", metavar="CSV", help="candidate poses: a measurement CSV with j*_deg (e.g. poses "
                   "already programmed or measured) (default: sampled)")
    p.add_argument("--pool-size", type=int_in(1, 10**6, "--pool-size"), default=r.pool_size,
                   help=f"sampled candidates without --pool (default {r.pool_size})")
    p.add_argument("--tool-start", type=_triple("--tool-start", 1e4, "x,y,z [mm]"), default=r.tool_start_mm,
                   metavar="X,Y,Z", help="the measured point (reflector) in the flange frame [mm] (default 0,0,0)")
    p.add_argument("--noise-mm", type=positive("--noise-mm"), default=None,
                   help="per-coordinate standard deviation of what the kinematic fit cannot explain [mm]: the tracker's "
                        f"noise and what the model leaves (default: --from-calibration's, else {d.noise_m * 1e3:g}, a "
                        "conservative level for real arms, stated as an assumption)")
    p.add_argument("--from-calibration", metavar="FILE", dest="from_calibration",
                   help="take the unexplained level from a previous calibration of a robot of the type: its kinematic "
                        "candidate's held-out RMS per coordinate")
    p.add_argument("--reregister", type=int_in(3, 10**6, "--reregister"), default=0, metavar="N",
                   help="also promise the error in another set-up whose registration is fitted anew on N poses "
                        "(evaluate --reregister N): the registration's own error added (default: the same set-up)")
    p.add_argument("--harmonics", type=int_in(0, 1024, "--harmonics"), default=d.harmonics, metavar="K",
                   help=f"cover each joint's range for a joint-error series of order K (default {d.harmonics}; "
                        "0: observability alone)")
    p.add_argument("--tracker", type=_triple("--tracker", 1e6, "x,y,z [mm]"), metavar="X,Y,Z",
                   help="tracker position in the user frame [mm]: keep the poses whose reflector sees it")
    p.add_argument("--cone", type=positive("--cone"), default=r.cone_deg, metavar="DEG",
                   help="with --tracker: the reflector's acceptance half-angle about the flange normal [deg] "
                        f"(default {r.cone_deg:g})")
    p.add_argument("-o", "--output", required=True, metavar="CSV", help="the planned poses (measurement CSV "
                   "without measured columns)")
    p.add_argument("--program", metavar="FILE", help="also write the program that visits the poses for the robot at "
                   "hand: URScript (movej) for a UR, PDL2 for a Comau (--format chooses another)")
    p.add_argument("--format", choices=["auto", "urscript", "pdl2"], default="auto",
                   help="--program's format, and --pdl for a robot that is no Comau (default auto: by the robot)")
    p.add_argument("--pdl", metavar="FILE", help="also write a PDL2 program that visits the poses (Comau C5G; another "
                   "robot needs --format pdl2)")
    add_seed(p, "sampled pool")
    p.add_argument("--near", type=_joints("--near"), default=None, metavar="J1,..,Jn",
                   help="keep the pool to one IK branch: every joint within --within of this configuration [deg] "
                        "(e.g. the program's home; with --cnfg on a closed-form arm: its flags as well)")
    p.add_argument("--within", type=positive("--within"), default=r.within_deg, metavar="DEG",
                   help=f"with --near: the largest joint difference [deg] (default {r.within_deg:g})")
    p.add_argument("--floor", type=_floor, default=r.floor_mm, metavar="Z|none",
                   help="no pose with a joint origin or the TCP below the plane z = Z of the robot's base frame [mm] "
                        "(default 0: the base plane; 'none': no floor)")
    p.add_argument("--link-radius", type=positive("--link-radius"), default=None, metavar="MM",
                   help="the links' capsules for the self-collision check: no two links joined through more than "
                        "two radii of chain closer than their radii [mm] (default: 3 %% of the chain's length)")
    add_output_flags(p, quiet=True)
    p.set_defaults(func=cmd_plan)


def _joints(what):
    import argparse

    def parse(text):
        v = [plain_number(t.strip(), what) for t in text.split(",")]
        if not v or not all(abs(x) <= 1e5 for x in v):
            raise argparse.ArgumentTypeError(f"{what}: joint angles within +-1e5 deg, comma-separated")
        return v
    return parse


def _floor(text):
    import argparse

    if text == "none":
        return None
    v = plain_number(text, "--floor")
    if not abs(v) <= 1e5:
        raise argparse.ArgumentTypeError(f"--floor: {v:g} mm is beyond +-1e5 mm")
    return v


def cmd_plan(args) -> int:
    from elmcal.control import cell as C
    from elmcal.control import planning, programs

    if args.pool and args.box is not None:
        raise InputError("--box selects the sampled pool: with --pool the file's poses are the candidates")
    if args.pool or (args.box is None and C.cell_defaults(args.robot)["box"] is None):
        args.box = "unused"
    args.branch_cnfg = args.cnfg  # given: the pool's branch (the cell's default flags do not filter)
    cell = _cell(args)  # sets args.box: the one given, the robot's default volume, or None (the joint space)
    robot_name = cell.robot.name
    if args.pdl:  # before the work: PDL2 for a UR is asked for
        programs.require_format(robot_name, "pdl2", args.format == "pdl2", "plan --pdl")
    program_format = programs.choose_format(robot_name, args.format) if args.program else None
    if program_format == "csv":
        raise InputError(f"plan --program: '{robot_name}' has no program format elmcal writes; the plan (-o) is its "
                         "joint CSV (or give --format urscript or pdl2)")
    req = planning.PlanRequest(
        poses=args.poses, target_mm=args.target_mm, pool=args.pool, pool_size=args.pool_size, box=args.box,
        seed=args.seed, floor_mm=args.floor, link_radius_mm=args.link_radius, cnfg=args.branch_cnfg, near_deg=args.near,
        within_deg=args.within, noise_mm=args.noise_mm, from_calibration=args.from_calibration, harmonics=args.harmonics,
        tracker_mm=args.tracker, cone_deg=args.cone, tool_start_mm=args.tool_start, reregister=args.reregister)
    with progress(args, "plan") as show:
        job = planning.plan_measurements(cell, req, show)
    for note in job["notes"]:
        print(note, file=sys.stderr)
    r, Q, ids = job["result"], job["Q"], job["ids"]
    args.noise_mm, args.noise_source, args.excluded = job["noise_mm"], job["noise_source"], job["excluded"]
    T, E = planning.write(args.output, cell, Q, ids, r,
                          comments=[f"elmcal plan: robot {args.robot}, {len(Q)} of {job['visible']} candidate poses, "
                                    f"noise {args.noise_mm:g} mm, harmonics {args.harmonics}"])
    if args.pdl:
        planning.write_pdl(args.pdl, "elmcal_plan", cell, Q, T, E)
    if program_format == "pdl2":
        planning.write_pdl(args.program, "elmcal_plan", cell, Q, T, E)
    elif program_format == "urscript":
        programs.write_urscript(args.program, "elmcal_plan", np.degrees(Q), "planned measurement",
                                comments=[f"elmcal plan: robot {args.robot}, {len(Q)} poses"])
    summary = _summary(args, r, job["pool"], job["visible"])
    if args.json:
        emit(summary)
    else:
        _print(summary, r)
    return 0


def _summary(args, r, n_pool, n_visible) -> dict:
    from elmcal import calibration as C  # the units reports show

    ident = [p for p in r.params if p.identified]
    return {
        "poses": len(r.selected), "pool": n_pool, "visible": n_visible, "identified": r.rank,
        "parameters": len(r.params), "observability_index": r.observability_index,
        "condition_number": r.condition_number, "noise_mm": args.noise_mm, "noise_source": args.noise_source,
        "predicted_rms_mm": r.predicted_rms_m * 1e3, "predicted_measured_rms_mm": r.predicted_measured_rms_m * 1e3,
        "reregister": args.reregister,
        "predicted_reregistered_rms_mm": r.predicted_reregistered_rms_m * 1e3 if args.reregister else None,
        "coverage": [{"joint": c.joint, "cells": c.cells, "covered": c.covered,  # revolute joints only (series)
                      "max_gap_deg": float(np.degrees(c.max_gap_rad))} for c in r.coverage],
        "travel_deg": float(np.degrees(r.travel_rad)), "travel_mm": float(r.travel_m * 1e3), "time_s": r.time_s,
        "std": {p.name: p.std * C.SHOWN_UNITS[p.unit][0] for p in ident},
        "output": args.output, "pdl": args.pdl, "program": args.program,
        "excluded": getattr(args, "excluded", None),  # the sampled pool: configurations drawn and left out, and why
        "floor_mm": args.floor, "link_radius_mm": args.link_radius,
    }


def _print(s, r) -> None:
    from elmcal import calibration as C  # the units reports show

    print(f"planned {s['poses']} of {s['visible']} candidate poses"
          + (f" ({s['pool'] - s['visible']} not visible from the tracker)" if s['visible'] < s['pool'] else "")
          + f" in {s['time_s']:.2f} s: {s['identified']} of {s['parameters']} parameters identifiable, "
          f"observability index {s['observability_index']:.3g}, condition {s['condition_number']:.3g}")
    ex = s["excluded"]
    if ex and (ex["floor"] or ex["links"] or ex.get("branch")):
        floor = "no floor" if s["floor_mm"] is None else f"z < {s['floor_mm']:g} mm in the base frame"
        print(f"  the pool: of {ex['drawn']} configurations drawn in the volume, {ex['floor']} left out below the floor "
              f"({floor}), {ex['links']} with two links closer than their capsules (--floor, --link-radius)"
              + (f", {ex['branch']} on another IK branch (--cnfg, --near)" if ex.get("branch") else ""))
    print(f"  expected on new poses: {s['predicted_measured_rms_mm']:.3f} mm RMS as measured, of which the "
          f"identified model's own error {s['predicted_rms_mm']:.4f} mm (assuming {s['noise_mm']:.3g} mm per "
          f"coordinate unexplained by the kinematic model and the tracker: {s['noise_source']})")
    if s["reregister"]:
        print(f"  in another set-up registered anew on {s['reregister']} poses: {s['predicted_reregistered_rms_mm']:.3f} "
              "mm RMS (the registration's own error added; what the set-up change does is not in it)")
    by_n = r.predicted_rms_by_n_m
    marks = sorted({m for m in (r.rank, 2 * r.rank, len(by_n) // 2, len(by_n)) if 1 <= m <= len(by_n)})
    print("  greedy sequence: " + ", ".join(f"N={m} {by_n[m - 1] * 1e3:.4f} mm" for m in marks))
    for c in s["coverage"]:
        print(f"  {c['joint']:<22} {c['covered']}/{c['cells']} cells of the pool's range, largest gap "
              f"{c['max_gap_deg']:.1f} deg")
    io = core.IdentificationOptions()  # the planner's typical deviations: the largest standard errors relative to them
    worst = sorted((p for p in r.params if p.identified),
                   key=lambda p: -(p.std / {"m": io.prior_length_m, "rad": io.prior_angle_rad, "ratio": io.prior_scale}[p.unit]))
    print("  largest predicted standard errors: " + ", ".join(
        f"{p.name} {p.std * C.SHOWN_UNITS[p.unit][0]:.4f} {C.SHOWN_UNITS[p.unit][1]}" for p in worst[:3]))
    print(f"  travel {s['travel_deg']:.0f} deg" + (f" and {s['travel_mm']:.0f} mm of the prismatic joints"
                                                     if s["travel_mm"] > 0 else "")
          + " (sum of the largest joint move between poses)")
    print(f"wrote {s['output']}" + "".join(f" and {s[k]}" for k in ("pdl", "program") if s[k]))
