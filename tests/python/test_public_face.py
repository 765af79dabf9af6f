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


def _module_imports():
    """Every module of the package and the package modules it imports, at its top or inside a function."""
    mods = {}
    for f in sorted(PKG.rglob("*.py")):
        rel = f.relative_to(PKG.parent).with_suffix("")
        name = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
        mods[name] = f
    graph = {}
    for name, f in mods.items():
        pkg = name if f.name == "__init__.py" else name.rsplit(".", 1)[0]
        deps = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom):
                base = ".".join(pkg.split(".")[:len(pkg.split(".")) - node.level + 1] if node.level else [])
                base = ".".join(x for x in (base, node.module or "") if x) if node.level else (node.module or "")
                for a in node.names:
                    deps.add(f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base)
            elif isinstance(node, ast.Import):
                deps |= {a.name for a in node.names}
        graph[name] = {d for d in deps if d in mods and d != name}
    return graph


def test_no_two_modules_import_each_other():
    """The package's modules import downwards only: no cycle, counting the imports made inside functions
    (calibration and plausibility imported each other)."""
    graph = _module_imports()

    def reaches(a, b):
        seen, todo = set(), [a]
        while todo:
            for m in graph[todo.pop()] - seen:
                if m == b:
                    return True
                seen.add(m)
                todo.append(m)
        return False

    cycles = sorted({tuple(sorted((a, b))) for a in graph for b in graph[a] if reaches(b, a)})
    assert cycles == [], cycles


def test_the_command_line_starts_without_the_heavy_libraries():
    """`import elmcal.cli` (every command's start) loads no scikit-learn, SciPy, matplotlib, Jinja2 or
    tqdm: each loads where a command needs it (scikit-learn with the first estimator: `elmcal --help`
    took 1.5 s with it, 0.25 s without, most of that NumPy)."""
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-X", "importtime", "-c", "import elmcal.cli"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    loaded = {line.split("|")[-1].strip() for line in p.stderr.splitlines() if line.startswith("import time:")}
    heavy = {m for m in loaded if m.split(".")[0] in {"sklearn", "scipy", "matplotlib", "jinja2", "tqdm", "pandas"}}
    assert heavy == set(), sorted(heavy)[:10]
    assert "elmcal.cli" in loaded
    assert elmcal.ELMRegressor.__name__ == "ELMRegressor"  # the estimators still load on first use
