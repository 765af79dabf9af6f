"""Argument helpers shared by the command modules: value parsers, the option groups of a
cell and of compensation, and the small printers. No computation lives here."""
from __future__ import annotations

import argparse
import sys

import json
import os

from elmcal import Error, InputError, core, load_robot
from elmcal.control import comau


def plain_number(text, what) -> float:
    """One option's value as a plain decimal (elmcal.io.parse_number: no '1_000', 'inf', hex, spaces),
    or an argparse error naming the option: the one strict parse of every numeric option."""
    from elmcal.io import parse_number

    try:
        return parse_number(text, f"{what}: ")
    except InputError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def int_in(lo, hi, what):
    """An argparse type: a whole number in [lo, hi] (the message names the option)."""
    import re

    def parse(text):
        if not re.fullmatch(r"[+-]?[0-9]+", text):
            raise argparse.ArgumentTypeError(f"{what}: '{text[:40]}' is not a whole number")
        v = int(text)
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{what}: {v} is out of range ({lo}..{hi})")
        return v
    return parse


def hidden_arg(what):
    """--hidden: 'auto' or a whole number of neurons in 1..100000."""
    ints = int_in(1, 100000, what)
    return lambda text: text if text == "auto" else ints(text)


def emit(obj) -> None:
    """Print one JSON object on stdout; a non-finite number is an error (JSON has none)."""
    try:
        text = json.dumps(obj, allow_nan=False)
    except ValueError:
        raise Error("the result holds a non-finite number (an input far out of range?): no JSON printed") from None
    print(text)


#: The arguments of each command that name files it reads and files it writes, and folders it writes.
_READS = ("data", "targets", "file", "model", "robot", "pool")
_WRITES = ("output", "urdf", "pdl", "program")
_WRITES_FOLDER = ("report",)  # calibrate --report DIR (report's -o DIR: its output is a folder)
_FOLDER_OUTPUT = ("report",)  # the commands whose --output is a folder


def _same(a: str, b: str) -> bool:
    """The same file: the same resolved path, or (both existing) the same device and inode."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    return os.path.exists(a) and os.path.exists(b) and os.path.samefile(a, b)


def _inside(path: str, folder: str) -> bool:
    p, f = os.path.realpath(path), os.path.realpath(folder)
    return p == f or p.startswith(f.rstrip(os.sep) + os.sep)


def _named_paths(args):
    """(writes, folders written, reads) of a command as (flag key, path) lists."""
    cmd = getattr(args, "command", None)
    named = lambda keys: [(k, getattr(args, k)) for k in keys if getattr(args, k, None) not in (None, "-")]
    writes, folders, reads = named(_WRITES), named(_WRITES_FOLDER), named(_READS)
    if cmd in _FOLDER_OUTPUT:
        folders += [w for w in writes if w[0] == "output"]
        writes = [w for w in writes if w[0] != "output"]
    if cmd == "validate" and getattr(args, "model", None):  # validate writes its model
        writes.append(("model", args.model))
        reads = [r for r in reads if r[0] != "model"]
    return writes, folders, reads


def _flag(key: str) -> str:
    return "--" + key.replace("_", "-")


def _check_writable(kw: str, w: str) -> None:
    if os.path.isdir(w):
        raise InputError(f"cannot write '{w}' ({_flag(kw)}): it is a folder")
    folder = os.path.dirname(os.path.abspath(w))
    if not os.path.isdir(folder):
        raise InputError(f"cannot write '{w}' ({_flag(kw)}): folder '{folder}' does not exist")
    if not os.access(folder, os.W_OK) or (os.path.exists(w) and not os.access(w, os.W_OK)):
        raise InputError(f"cannot write '{w}' ({_flag(kw)}): permission denied")


def check_paths(args) -> None:
    """Before any work: no output may be one of the inputs or another output (compared by resolved path,
    and by device and inode where they exist), nor lie in a folder the command replaces; every output's
    folder must exist and be writable, and a file output must not be a folder."""
    writes, folders, reads = _named_paths(args)
    for i, (kw, w) in enumerate(writes):
        for kr, r in reads:
            if _same(r, w):
                raise InputError(f"output '{w}' ({_flag(kw)}) is the input '{r}' ({_flag(kr)}): refused (it would "
                                 "replace what it reads)")
        for kv, v in writes[i + 1:]:
            if _same(w, v):
                raise InputError(f"{_flag(kw)} '{w}' and {_flag(kv)} '{v}' are the same file: refused (one would "
                                 "replace the other)")
        for kf, f in folders:
            if _inside(w, f):
                raise InputError(f"{_flag(kw)} '{w}' lies in the folder {_flag(kf)} '{f}' writes: refused (the "
                                 "folder is replaced as a unit)")
        _check_writable(kw, w)
    for kf, f in folders:
        for kr, r in reads:
            if _inside(r, f):
                raise InputError(f"{_flag(kf)} '{f}' holds the input '{r}' ({_flag(kr)}): refused (the folder is "
                                 "replaced as a unit)")


def _pos_arg(what):
    def parse(text):
        try:
            return comau.parse_pos(text, what)
        except InputError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
    return parse


def add_chain_args(p):
    """--base-link and --tip-link beside a --robot: the chain of a URDF that is a tree."""
    p.add_argument("--base-link", default="", metavar="LINK",
                   help="the chain's base link in the robot's URDF (default: its root)")
    p.add_argument("--tip-link", default="", metavar="LINK",
                   help="the chain's tip link (default: the single leaf; a tree with a gripper, a head or "
                        "wheels needs it: `elmcal info --robot FILE` lists the leaves)")


def robot_choice(args) -> None:
    """args.robot as a RobotChoice carrying --base-link/--tip-link (one place for every command)."""
    from elmcal import RobotChoice

    base, tip = getattr(args, "base_link", ""), getattr(args, "tip_link", "")
    if not hasattr(args, "robot") or not (base or tip):
        return
    if args.robot is None:
        raise InputError(f"--{'tip' if tip else 'base'}-link names a link of the robot's URDF: give --robot too")
    args.robot = RobotChoice(args.robot, base, tip)


def _add_robot_args(p):
    p.add_argument("--robot", default="ns12-185", help="preset name (ns12-185, ur10) or URDF path (default: ns12-185)")
    add_chain_args(p)
    p.add_argument("--base", type=_pos_arg("--base"), metavar="X,Y,Z,E1,E2,E3",
                   help="$BASE: world -> robot base [mm, ZYZ deg] (default: identity)")
    p.add_argument("--uframe", type=_pos_arg("--uframe"), metavar="X,Y,Z,E1,E2,E3",
                   help="$UFRAME: world -> user frame [mm, ZYZ deg] (default: identity; the thesis uses "
                        "0,0,0,0,0,30)")
    p.add_argument("--tool", type=_pos_arg("--tool"), metavar="X,Y,Z,E1,E2,E3",
                   help="$TOOL: flange -> TCP [mm, ZYZ deg] (default: identity, the TCP is the flange)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def add_output_flags(p, json=True, quiet=False) -> None:
    """--json (one JSON object on stdout) and --quiet (no progress on stderr)."""
    if json:
        p.add_argument("--json", action="store_true", help="print one JSON object on stdout (progress and "
                       "warnings stay on stderr)")
    if quiet:
        p.add_argument("--quiet", action="store_true", help="no progress on stderr (a bar on a terminal, one line "
                       "per stage otherwise)")


def add_seed(p, what="random draws", default=0) -> None:
    p.add_argument("--seed", type=int_in(0, 2**63 - 1, "--seed"), default=default,
                   help=f"seed of the {what}; the same seed gives the same result (default {default})")


def add_force(p) -> None:
    p.add_argument("--force", action="store_true", help="take measurements that fail the plausibility checks "
                   "(joints beyond the limits or in radians, a nominal miss beyond 50 mm) as they are (default: "
                   "refused, with what they probably are)")


def add_reregister(p, what: str) -> None:
    """--reregister N: a calibration of calibrate seen from another tracker set-up."""
    p.add_argument("--reregister", type=int_in(0, 10**7, "--reregister"), default=0, metavar="N",
                   help=f"register the tracker anew on N poses spread over the file (another set-up) and {what} "
                        "the others (default 0: the calibration's own registration)")


def fraction(what):
    """An argparse type: a number in [0, 1)."""
    def parse(text):
        v = plain_number(text, what)
        if not 0.0 <= v < 1.0:
            raise argparse.ArgumentTypeError(f"{what}: {v:g} is not a fraction in [0, 1)")
        return v
    return parse


def positive(what):
    """An argparse type: a finite number > 0."""
    def parse(text):
        v = plain_number(text, what)
        if not (v > 0 and v < float("inf")):
            raise argparse.ArgumentTypeError(f"{what}: {v:g} must be finite and > 0")
        return v
    return parse


def float_in(lo, hi, what):
    """An argparse type: a plain decimal in [lo, hi] (the message names the option)."""
    def parse(text):
        v = plain_number(text, what)
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{what}: {v:g} is out of range ({lo:g}..{hi:g})")
        return v
    return parse


def _setup(args):
    fr = comau.frames(args.base, args.uframe, args.tool)
    robot = load_robot(args.robot).with_base(fr.base).with_tool(fr.tool)
    return robot, fr


def _fmt(v, nd=3):
    return ", ".join(f"{x:.{nd}f}" for x in v)


def numbers(what, count, limit, names):
    """An argparse type: `count` comma-separated plain decimals, each finite and within +-limit (the
    message names the option and what the values are)."""
    from elmcal.io import parse_number

    def parse(text):
        parts = text.split(",")
        if len(parts) != count:
            raise argparse.ArgumentTypeError(f"{what}: expected {count} comma-separated values {names}, "
                                             f"got {len(parts)}")
        try:
            v = tuple(parse_number(x.strip(), f"{what}: ") for x in parts)
        except InputError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
        for x in v:
            if abs(x) > limit:
                raise argparse.ArgumentTypeError(f"{what}: {x:g} is beyond +-{limit:g}")
        return v
    return parse


#: --box: six coordinates [mm] within a kilometre
_box = numbers("--box", 6, 1e6, "x0,x1,y0,y1,z0,z1 [mm]")


def _triple(what, limit=1e6, names="x,y,z"):
    return numbers(what, 3, limit, names)


def _add_cell_args(p, twin=True, box=True, robot_help=None):
    if robot_help is None:
        p.add_argument("--robot", default="ns12-185", help="preset name (ns12-185, ur10, wam7) or URDF path "
                       "(default: ns12-185)")
    else:
        p.add_argument("--robot", default=None, help=robot_help)
    add_chain_args(p)
    p.add_argument("--uframe", type=_pos_arg("--uframe"), default=None, metavar="X,Y,Z,E1,E2,E3",
                   help="user frame of targets and measurements in the base frame [mm, ZYZ deg] (default: "
                        "ns12-185 the thesis's 0,0,0,0,0,30; other robots 0,0,0,0,0,0)")
    p.add_argument("--cnfg", default=None, help="arm configuration string for the IK, e.g. 'W' (default: "
                   "ns12-185 'W', others '')")
    p.add_argument("--orientation", type=_triple("--orientation", 1e5, "e1,e2,e3 [ZYZ deg]"), default=None, metavar="E1,E2,E3",
                   help="TCP orientation of the poses, ZYZ deg (default: ns12-185 0,90,0; others 0,180,0)")
    if twin:
        p.add_argument("--twin", default=None, help="the simulated real robot: preset (thesis: upper arm +2 mm, "
                       "forearm +3 mm; realistic: geometry, compliance, noise; ur10: with gear harmonics) or a "
                       "TOML file (default: realistic for ns12-185, ur10 for ur10)")
        p.add_argument("--twin-seed", type=int_in(0, 2**63 - 1, "--twin-seed"), default=1,
                       help="seed of the twin's noise (default 1)")
    if box:
        p.add_argument("--box", type=_box, default=None, metavar="X0,X1,Y0,Y1,Z0,Z1",
                       help="measurement volume [mm] in the user frame (default: ns12-185 the thesis's "
                            "800,1400,-600,399,312,1311; ur10 -500,500,400,900,100,700)")


def _add_compensation_args(p: argparse.ArgumentParser) -> None:
    """A calibration, a CSV of targets and where to write the commands (compensate, export-pdl)."""
    p.add_argument("model", help="calibration file (elmcal calibrate or fit), or an elmcal-model file")
    p.add_argument("targets", help="CSV with x_mm,y_mm,z_mm per target (optionally e1_deg,e2_deg,e3_deg: ZYZ "
                   "orientation; j1_deg..: an IK seed), in the calibration's target frame")
    p.add_argument("--robot", default=None, help="check the calibration's robot (preset or URDF); for "
                                                   "elmcal-model files the robot (default ns12-185)")
    add_chain_args(p)
    p.add_argument("--uframe", type=_pos_arg("--uframe"), default=None, metavar="X,Y,Z,E1,E2,E3",
                   help="user frame of the targets in the base frame [mm, ZYZ deg] (default: the file's cell)")
    p.add_argument("--cnfg", default=None, help="arm configuration for the first IK (default: the file's cell)")
    p.add_argument("--orientation", type=_triple("--orientation", 1e5, "e1,e2,e3 [ZYZ deg]"), default=None, metavar="E1,E2,E3",
                   help="TCP orientation of targets that give none, ZYZ deg (default: the file's cell)")
    max_corr_mm = core.CompensatorOptions().max_correction_m * 1000.0  # the C++ default
    p.add_argument("--max-correction", type=positive("--max-correction"), default=max_corr_mm,
                   help=f"bound on each correction [mm] (default {max_corr_mm:g})")
    policy = str(core.CompensatorOptions().policy).split(".")[-1]  # the C++ default
    p.add_argument("--policy", choices=["skip", "clamp"], default=policy,
                   help="targets outside a learned part's domain: leave that part out (skip), or hold it at the "
                        f"domain's edge (clamp); default {policy}")


def _cell(args):
    """The cell of a command (cell.cell_of: the options given, the robot's defaults for the rest);
    None for fit without --robot. Sets args.box and args.twin to the robot's defaults where unset."""
    from elmcal.control import cell

    if args.robot is None:  # fit without a robot: no cell
        given = [k for k in ("uframe", "cnfg", "orientation") if getattr(args, k, None) is not None]
        if given:
            raise InputError(f"--{given[0]} describes the robot's cell: give --robot too")
        return None
    d = cell.cell_defaults(args.robot)  # what the command prints and records: the values used
    for k in ("uframe", "cnfg", "orientation"):
        if getattr(args, k, None) is None:
            setattr(args, k, d[k])
    c, box, twin = cell.cell_of(args.robot, args.uframe, args.cnfg, args.orientation, getattr(args, "box", "unused"))
    if hasattr(args, "box"):
        args.box = box
    if hasattr(args, "twin") and args.twin is None:
        if twin is None:
            raise InputError(f"robot '{c.robot.name}' has no default twin: give --twin FILE.toml")
        args.twin = twin
    return c


def _twin(args, cell):
    from elmcal.twin import Twin

    return Twin.from_preset(args.twin, cell.robot, seed=args.twin_seed)


def _print_stats(label, st, width=8, what=""):
    print(f"  {label:<{width}} mean {st['mean_mm']:.4f}  rms {st['rms_mm']:.4f}  p95 {st['p95_mm']:.4f}  "
          f"max {st['max_mm']:.4f} mm" + (f"  ({what})" if what else ""))


def progress(args, job):
    """The progress display of a command (elmcal.progress.Progress); silent with --quiet."""
    from elmcal.progress import Progress

    return Progress(job, quiet=getattr(args, "quiet", False))


def _report_dropped(poses, keep):
    dropped = [p for p, k in zip(poses, keep) if not k]
    if dropped:
        print(f"warning: {len(dropped)} target(s) without joints to execute (their rows have empty fields): pose "
              + ", ".join(map(str, dropped[:20])) + (" ..." if len(dropped) > 20 else ""), file=sys.stderr)
