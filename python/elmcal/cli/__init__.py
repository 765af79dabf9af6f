"""The ``elmcal`` command line: the parser and the dispatch. Each command is a thin adapter
(parse -> call a service -> print) in kinematics.py, elm.py, workflow.py or calibration.py;
files, arguments and reports use mm and degrees."""
from __future__ import annotations

import argparse
import sys

from .. import Error, core
from ._args import _add_cell_args, _add_compensation_args, _add_robot_args, _triple, check_paths, hidden_arg, int_in
from .calibration import cmd_calibrate, cmd_convert
from .elm import cmd_elm_predict, cmd_elm_train, cmd_thesis
from .kinematics import cmd_demo, cmd_info, cmd_jnt_to_pos, cmd_pos_to_jnt
from .workflow import (cmd_compensate, cmd_evaluate, cmd_export_pdl, cmd_fit, cmd_iso9283, cmd_simulate,
                       cmd_validate)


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
    p.add_argument("--seeds", type=int_in(1, 10000, "--seeds"), default=20, help="datasets/weight draws to average over (default 20)")
    p.add_argument("--plots", metavar="DIR", help="write the figure 20-23 analogs and a before/after plot here")
    p.add_argument("--json", action="store_true", help="print only one JSON object on stdout")
    p.set_defaults(func=cmd_thesis)

    pe = sub.add_parser("elm", help="the thesis's elm_train / elm_predict on its text format")
    esub = pe.add_subparsers(dest="elm_command", required=True)
    p = esub.add_parser("train", help="train on FILE (first column target, the rest inputs)")
    p.add_argument("file")
    p.add_argument("--type", choices=["regression", "classification"], default="regression",
                   help="regression (targets are numbers) or classification (targets are whole-number labels); "
                        "default regression")
    d = core.ElmOptions()  # the C++ defaults
    p.add_argument("--hidden", type=hidden_arg("--hidden"), default=d.hidden,
                   help=f"hidden neurons, or 'auto' (size and --alpha chosen by leave-one-out); default {d.hidden}")
    p.add_argument("--activation", default=core.name_of(d.activation), choices=["sig", "sin", "hardlim", "tanh", "rbf"],
                   help=f"hidden activation; default {core.name_of(d.activation)}")
    p.add_argument("--init", default=core.name_of(d.init), choices=["huang", "standardized"],
                   help="random input weights: huang (uniform [-1, 1], as the thesis) or standardized "
                        f"(inputs scaled to unit range first); default {core.name_of(d.init)}")
    p.add_argument("--solver", default=core.name_of(d.solver), choices=["cod", "ridge"],
                   help="output weights: cod (Moore-Penrose, as the thesis's pinv) or ridge; "
                        f"default {core.name_of(d.solver)}")
    p.add_argument("--alpha", type=float, default=d.alpha,
                   help=f"ridge regularisation (with --solver ridge), dimensionless; default {d.alpha:g}")
    p.add_argument("--seed", type=int_in(0, 2**63 - 1, "--seed"), default=d.seed,
                   help=f"random-weight seed; default {d.seed}")
    p.add_argument("-o", "--output", required=True, metavar="MODEL")
    p.set_defaults(func=cmd_elm_train)
    p = esub.add_parser("predict", help="predict FILE with MODEL, print time and accuracy")
    p.add_argument("model")
    p.add_argument("file")
    p.add_argument("-o", "--output", metavar="OUT", help="write one prediction per line")
    p.set_defaults(func=cmd_elm_predict)

    p = sub.add_parser("simulate", help="plan poses, measure them on a twin, write a measurement CSV")
    _add_cell_args(p)
    p.add_argument("--poses", type=int_in(1, 10**7, "--poses"), default=150)
    p.add_argument("--dropout", type=float, default=0.0, help="fraction of poses the tracker misses")
    p.add_argument("--seed", type=int_in(0, 2**63 - 1, "--seed"), default=0)
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("fit", help="fit an error model from a measurement CSV (no URDF needed)")
    p.add_argument("data")
    p.add_argument("-o", "--output", required=True, metavar="MODEL")
    p.add_argument("--inputs", choices=["xyz", "joints"], default="xyz")
    p.add_argument("--hidden", type=hidden_arg("--hidden"), default="auto")
    p.add_argument("--solver", choices=["cod", "ridge"], default="ridge")
    p.add_argument("--seed", type=int_in(0, 2**63 - 1, "--seed"), default=0)
    _add_cell_args(p, twin=False, box=False)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_fit)

    p = sub.add_parser("evaluate", help="error before (|e|) and after (|e - e_hat|) a model on a measurement CSV")
    p.add_argument("model", help="an error model (elmcal fit) or a calibration file (elmcal calibrate)")
    p.add_argument("data")
    p.add_argument("--reregister", type=int_in(0, 10**7, "--reregister"), default=0, metavar="N",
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
    p.add_argument("--poses", type=int_in(1, 10**7, "--poses"), default=150, help="programmed identification poses")
    p.add_argument("--validation", type=int_in(1, 10**6, "--validation"), default=50)
    p.add_argument("--dropout", type=float, default=0.25, help="fraction of poses the camera misses")
    p.add_argument("--inputs", choices=["xyz", "joints"], default="xyz")
    p.add_argument("--seed", type=int_in(0, 2**63 - 1, "--seed"), default=0)
    p.add_argument("--model", help="where to keep the identified model (default: a temporary folder)")
    p.add_argument("--plots", metavar="DIR", help="write the pre/post plot here")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("iso9283", help="ISO 9283 AP and RP on a twin, before and (with --model) after")
    _add_cell_args(p)
    p.add_argument("--model")
    p.add_argument("--cycles", type=int_in(1, 10**5, "--cycles"), default=30)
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
    p.add_argument("--holdout-every", type=int_in(0, 10**6, "--holdout-every"), default=4, help="hold out every Nth pose for the report (0: none)")
    folds = core.CalibrateOptions().folds  # the C++ default
    p.add_argument("--cv", type=int_in(2, 1000, "--cv"), default=folds, help=f"folds of the cross-validation (default {folds})")
    p.add_argument("--candidates", help="comma-separated subset of " + ",".join(core.calibration_candidates())
                   + " (default: all)")
    p.add_argument("--tool-start", type=_triple("--tool-start"), default=(0.0, 0.0, 0.0), metavar="X,Y,Z",
                   help="start value of the measured point in the flange frame [mm]")
    p.add_argument("--robust", action="store_true", help="Huber loss (0.3 mm) against outliers")
    p.add_argument("--seed", type=int_in(0, 2**63 - 1, "--seed"), default=0)
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_calibrate)

    p = sub.add_parser("demo", help="the main job on the built-in NS 12-1.85 (what `make demo` runs)")
    p.set_defaults(func=cmd_demo)
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        check_paths(args)
        return args.func(args)
    except Error as e:
        print(f"elmcal: error: {e}", file=sys.stderr)
        return 2
