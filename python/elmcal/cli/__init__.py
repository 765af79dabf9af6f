"""The ``elmcal`` command line: the parser and the dispatch. Each command is a thin adapter
(parse -> call a service -> print) in kinematics.py, elm.py, workflow.py, calibration.py or planning.py;
files, arguments and reports use mm and degrees."""
from __future__ import annotations

import argparse
import sys

import re
import signal

from elmcal import Error
from elmcal.cli import calibration, elm, kinematics, planning, workflow
from elmcal.cli._args import check_paths, robot_choice

EPILOG = ("Files, options and reports use mm and degrees. Exit codes: 0 done, 2 bad input (the message names "
          "the file, line or option), 3 not reachable / outside the joint limits.")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="elmcal", description="Absolute calibration of industrial robot arms: "
                                 "measure where the tool goes, learn the error, compensate the commands.",
                                 epilog=EPILOG)
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    kinematics.register(sub)
    elm.register(sub)
    workflow.register(sub)
    calibration.register(sub)
    planning.register(sub)
    return ap


# A value that starts with '-' and holds a comma (-100,0,0,0,0,30) is a list of numbers, not an
# option: argparse would take it for one and say "expected one argument".
_NEGATIVE_LIST = re.compile(r"^-\.?\d[\d.eE+-]*(,[-+]?[\d.eE+-]*)+$")


def _join_negative_lists(argv):
    out = []
    for a in argv:
        if out and _NEGATIVE_LIST.match(a) and out[-1].startswith("--") and "=" not in out[-1]:
            out[-1] = f"{out[-1]}={a}"
        else:
            out.append(a)
    return out




def main(argv=None) -> int:
    argv = _join_negative_lists(sys.argv[1:] if argv is None else list(argv))
    if hasattr(signal, "SIGPIPE"):  # `elmcal info | head`: end quietly, as other tools do
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    # SIGTERM ends the process at once, inside the core's computations too; every write holds it back
    # while it runs (elmcal.io.signals_deferred, elmcal::write_file_atomic), so nothing is left half-written.
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    args = build_parser().parse_args(argv)
    try:
        robot_choice(args)
        check_paths(args)
        return args.func(args)
    except Error as e:
        print(f"elmcal: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C: one line, the shell's code; atomic writes left nothing partial
        print("\nelmcal: interrupted", file=sys.stderr)
        return 130
