"""The package's public face: one module imports the compiled core, the names a
script needs are at the top level, and the Python defaults are the C++ ones."""
import ast
from pathlib import Path

import elmcal
from elmcal import core

PKG = Path(elmcal.__file__).resolve().parent


def test_only_the_core_module_imports_the_extension():
    offenders = []
    for f in sorted(PKG.glob("*.py")):
        if f.name == "core.py":
            continue
        for node in ast.walk(ast.parse(f.read_text())):
            names = []
            if isinstance(node, ast.ImportFrom):
                names = [node.module or ""] + [a.name for a in node.names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            if any(n == "_core" or n.endswith("._core") or n.startswith("_core") for n in names):
                offenders.append(f"{f.name}:{node.lineno}")
    assert offenders == [], f"import elmcal.core, not elmcal._core: {offenders}"


def test_the_public_names_are_exported():
    for name in ("ELMRegressor", "ELMClassifier", "Calibration", "Compensator", "CompensatorOptions",
                 "CalibrateOptions", "load_robot", "RobotModel", "AnalyticIK", "NumericIK", "__version__"):
        assert name in elmcal.__all__ and hasattr(elmcal, name), name
    assert elmcal.__version__ == core.__version__
    assert (PKG.parents[1] / "VERSION").read_text().strip() == elmcal.__version__ if (PKG.parents[1] / "VERSION").exists() \
        else elmcal.__version__.count(".") == 2


def test_python_defaults_are_the_option_structs():
    from elmcal import calibration as C

    o, c = C.options(), core.CalibrateOptions()
    for k in ("folds", "max_identification_poses", "max_residual_poses", "hidden_grid", "alpha_grid",
              "domain_margin", "domain_distance_factor"):
        assert getattr(o, k) == getattr(c, k), k
    assert list(C.CANDIDATES) == list(c.candidates)
    # the CLI's defaults are the C++ ones (not numbers written twice)
    from elmcal.cli import build_parser

    a = build_parser().parse_args(["compensate", "cal.json", "t.csv", "-o", "out.csv"])
    assert a.max_correction / 1000.0 == core.CompensatorOptions().max_correction_m
    assert a.policy == str(core.CompensatorOptions().policy).split(".")[-1]
    a = build_parser().parse_args(["calibrate", "d.csv", "--robot", "ur10", "-o", "c.json"])
    assert a.cv == core.CalibrateOptions().folds
    j = core.JointErrorOptions()
    assert j.harmonics_grid == [0, 4, 8, 16, 32, 64, 128] and j.margin_deg == o.joint_errors.margin_deg


def test_elm_defaults_are_the_cpp_option_struct():
    """ELMRegressor, ELMClassifier, `elm train` and core.ElmOptions share one set of defaults (C++'s)."""
    from elmcal.cli import build_parser

    d = core.ElmOptions()
    for cls in (elmcal.ELMRegressor, elmcal.ELMClassifier):
        p = cls().get_params()
        assert (p["n_hidden"], p["alpha"], p["random_state"]) == (d.hidden, d.alpha, d.seed), cls
        assert (p["activation"], p["init"], p["solver"]) == (core.name_of(d.activation), core.name_of(d.init),
                                                              core.name_of(d.solver)), cls
    a = build_parser().parse_args(["elm", "train", "f.txt", "-o", "m.json"])
    assert (a.hidden, a.alpha, a.seed, a.activation, a.init, a.solver) == (
        d.hidden, d.alpha, d.seed, core.name_of(d.activation), core.name_of(d.init), core.name_of(d.solver))
    # the binding's keyword defaults are the struct's too
    o = core.ElmOptions(hidden=d.hidden)
    assert (o.alpha, o.seed, o.chunk_rows, o.init, o.solver) == (d.alpha, d.seed, d.chunk_rows, d.init, d.solver)
