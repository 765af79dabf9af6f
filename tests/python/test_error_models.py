"""Error models of `elmcal fit` say what they fit: without --robot a robot-free model relative to
the file's own nominal points (evaluate and report use them; compensation refuses it, named), with
--robot the robot's FK must agree with the file's nominal points; evaluate and report refuse an
after-error beyond 2 x before + 1 mm, and name what "before" is."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from elmcal.data import measurements as M

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("ELMCAL_CONTROLLER", ROOT / "build/cpp/cpp/tools/elmcal-controller"))


def run(*a):
    return subprocess.run([sys.executable, "-m", "elmcal", *map(str, a)], capture_output=True, text=True)


@pytest.fixture(scope="module")
def arm(tmp_path_factory):
    """A UR-like file as a user has it: joints, nominal points x_mm.. and measured points mx_mm.. in
    the same frame (a UR10 twin with its gears' harmonics), and a second one in a user frame that is
    not the robot's base."""
    d = tmp_path_factory.mktemp("arm")
    for name, args in (("id", ("--poses", "600", "--seed", "1")), ("val", ("--poses", "150", "--seed", "2")),
                       ("shifted", ("--poses", "150", "--seed", "3", "--uframe", "400,-250,0,0,0,90"))):
        p = run("simulate", "--robot", "ur10", *args, "-o", d / f"{name}.csv")
        assert p.returncode == 0, p.stderr
    return d


def test_fit_without_a_robot_is_relative_to_the_files_nominal_points(arm):
    p = run("fit", arm / "id.csv", "-o", arm / "free.json", "--json")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["robot"] is None
    f = json.loads((arm / "free.json").read_text())
    assert f["robot"] is None and f["kind"] == "error_model"
    p = run("evaluate", arm / "free.json", arm / "val.csv", "--json")
    assert p.returncode == 0, p.stderr
    ev = json.loads(p.stdout)
    assert ev["frame"] == "file" and ev["before_is"].startswith("as measured")
    # before and after both from the file's nominal points: the model removes most of the error
    assert ev["after"]["mean_mm"] < 0.6 * ev["before"]["mean_mm"]
    assert ev["as_measured"]["mean_mm"] == pytest.approx(ev["before"]["mean_mm"])
    p = run("evaluate", arm / "free.json", arm / "val.csv")
    assert p.returncode == 0 and "no robot: relative to the file's nominal points" in p.stdout
    p = run("report", arm / "free.json", arm / "val.csv", "-o", arm / "rep-free")
    assert p.returncode == 0, p.stderr
    assert "no robot" in (arm / "rep-free" / "report.html").read_text()


@pytest.mark.parametrize("command", ["compensate", "export-pdl"])
def test_a_robot_free_model_cannot_compensate(arm, command):
    if not (arm / "free.json").exists():
        assert run("fit", arm / "id.csv", "-o", arm / "free.json").returncode == 0
    out = arm / f"never-{command}.out"
    p = run(command, arm / "free.json", arm / "val.csv", "-o", out)
    assert p.returncode == 2 and "fitted without a robot" in p.stderr and "--robot" in p.stderr
    assert "Traceback" not in p.stderr and not out.exists()


@pytest.mark.skipif(not BIN.exists(), reason="the controller is not built")
def test_the_controller_refuses_a_robot_free_model(arm):
    if not (arm / "free.json").exists():
        assert run("fit", arm / "id.csv", "-o", arm / "free.json").returncode == 0
    p = subprocess.run([str(BIN), "--model", str(arm / "free.json"), "--targets", str(arm / "val.csv"),
                        "--output", str(arm / "ctl.csv")], capture_output=True, text=True)
    assert p.returncode != 0 and "fitted without a robot" in p.stderr
    assert not (arm / "ctl.csv").exists()


def test_fit_with_a_robot_checks_its_fk_against_the_files_nominal_points(arm):
    p = run("fit", arm / "id.csv", "-o", arm / "ur.json", "--robot", "ur10", "--json")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["robot_fk_vs_nominal_mm"] < 1e-3
    # the file's nominal points are in a user frame the robot was not told about
    p = run("fit", arm / "shifted.csv", "-o", arm / "never.json", "--robot", "ur10")
    assert p.returncode == 2 and "mm (mean) from the file's nominal points" in p.stderr
    assert "elmcal calibrate" in p.stderr and not (arm / "never.json").exists()
    # told, it agrees
    p = run("fit", arm / "shifted.csv", "-o", arm / "shifted.json", "--robot", "ur10", "--uframe", "400,-250,0,0,0,90")
    assert p.returncode == 0, p.stderr
    # a cell option without a robot names the problem
    p = run("fit", arm / "id.csv", "-o", arm / "never.json", "--uframe", "0,0,0,0,0,0")
    assert p.returncode == 2 and "--uframe" in p.stderr and "--robot" in p.stderr


def test_evaluate_names_before_and_gives_the_nominal_re_registered(arm):
    assert run("fit", arm / "id.csv", "-o", arm / "ur.json", "--robot", "ur10").returncode == 0
    p = run("evaluate", arm / "ur.json", arm / "val.csv", "--json")
    assert p.returncode == 0, p.stderr
    ev = json.loads(p.stdout)
    assert ev["before_is"] == "as measured: measured - commanded"
    assert "nominal_registered" in ev and ev["nominal_registered"]["mean_mm"] <= ev["before"]["mean_mm"] + 1e-9
    p = run("evaluate", arm / "ur.json", arm / "val.csv")  # the three words, one meaning each
    for word, what in (("as measured", "measured - the commanded points"),
                       ("nominal (registered)", "the nominal robot registered on the data"), ("calibrated", "")):
        assert f"  {word} " in p.stdout and what in p.stdout, p.stdout
    assert "before" not in p.stdout and "raw" not in p.stdout


@pytest.mark.parametrize("command", ["evaluate", "report"])
def test_an_after_error_beyond_twice_before_plus_1mm_is_refused(arm, command):
    assert run("fit", arm / "id.csv", "-o", arm / "ur.json", "--robot", "ur10").returncode == 0
    d = M.read(arm / "val.csv")
    q = np.degrees(d["joints"]).copy()
    q[:, 1] += 5.0  # the joints no longer belong to the nominal and measured points
    M.write(arm / "wrong_joints.csv", joints=np.radians(q), xyz_mm=d["xyz_mm"], measured_mm=d["measured_mm"],
            orientation_deg=d["orientation_deg"])
    out = ["-o", arm / "rep-wrong"] if command == "report" else []
    p = run(command, arm / "ur.json", arm / "wrong_joints.csv", *out)
    assert p.returncode == 2 and "does not belong to this data" in p.stderr and "Traceback" not in p.stderr
    assert not (arm / "rep-wrong" / "report.html").exists()
