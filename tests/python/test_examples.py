"""The numbered examples run as they are, so README snippets cannot rot."""
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).resolve().parents[2] / "examples").glob("[0-9][0-9]_*.py"))
CPP = Path(__file__).resolve().parents[2] / "build/cpp/examples/example_compensator"


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(path):
    p = subprocess.run([sys.executable, str(path)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    assert p.stdout.strip()


@pytest.mark.skipif(not CPP.exists(), reason="C++ examples not built (make cpp builds them)")
def test_cpp_example_with_a_model(tmp_path):
    run = lambda *a: subprocess.run([sys.executable, "-m", "elmcal", *a], capture_output=True, text=True, check=True)
    run("simulate", "--twin", "thesis", "--poses", "300", "-o", str(tmp_path / "id.csv"))
    run("fit", str(tmp_path / "id.csv"), "-o", str(tmp_path / "m.json"), "--robot", "ns12-185", "--hidden", "20")
    p = subprocess.run([str(CPP), str(tmp_path / "m.json")], capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "status ok" in p.stdout
