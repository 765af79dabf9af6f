"""A URDF that is a tree (a mobile manipulator: wheels, a lifting torso, a UR10 arm, a pan-tilt
head): `info` lists its leaves, every command with --robot takes --base-link/--tip-link, the
calibration file records the chain, and compensate and the controller check it."""
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import elmcal
from conftest import run_cli

ROOT = Path(__file__).resolve().parents[2]
TREE = ROOT / "tests/data/mobile_manipulator.urdf"
BIN = Path(os.environ.get("ELMCAL_CONTROLLER", ROOT / "build/cpp/cpp/tools/elmcal-controller"))
ARM = ["--base-link", "torso_link", "--tip-link", "flange"]
LEAVES = {"flange": 7, "camera_link": 3, "wheel_left_link": 1, "wheel_right_link": 1}


def test_info_lists_the_leaves_of_a_tree_when_no_tip_is_named():
    p = run_cli("info", "--robot", TREE, "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["chain"] is None and {l["link"]: l["dof"] for l in d["leaves"]} == LEAVES
    text = run_cli("info", "--robot", TREE)
    assert text.returncode == 0 and "4 leaves" in text.stdout and "--tip-link" in text.stdout
    assert all(link in text.stdout for link in LEAVES)


@pytest.mark.parametrize("links, dof, first_joint", [
    (["--tip-link", "flange"], 7, "torso_lift_joint"),
    (ARM, 6, "shoulder_pan_joint"),
    (["--tip-link", "camera_link"], 3, "torso_lift_joint"),
    (["--base-link", "torso_link", "--tip-link", "camera_link"], 2, "head_pan_joint"),
])
def test_each_tip_of_the_tree_is_its_own_chain(links, dof, first_joint):
    p = run_cli("info", "--robot", TREE, *links, "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["dof"] == dof and d["joints"][0] == first_joint and d["tip_link"] == links[-1]
    # the Python loader takes the same chain
    r = elmcal.load_robot(str(TREE), links[1] if links[0] == "--base-link" else "", links[-1])
    assert r.dof == dof and r.joint_names[0] == first_joint


@pytest.mark.parametrize("links, needle", [
    (["--tip-link", "gripper_link"], "tip link 'gripper_link' does not exist; the leaves below 'base_footprint'"),
    (["--base-link", "camera_link", "--tip-link", "flange"], "the base is not an ancestor of the tip"),
    (["--base-link", "no_such_link", "--tip-link", "flange"], "base link 'no_such_link' does not exist"),
])
def test_a_link_not_in_the_tree_or_a_base_off_the_way_is_named(links, needle):
    p = run_cli("info", "--robot", TREE, *links)
    assert p.returncode == 2 and needle in p.stderr, p.stderr


def test_a_command_on_a_tree_without_a_tip_names_the_leaves(tmp_path):
    p = run_cli("simulate", "--robot", TREE, "--poses", "10", "-o", tmp_path / "m.csv")
    assert p.returncode == 2 and "--tip-link" in p.stderr and "'camera_link' (3 joints)" in p.stderr, p.stderr
    assert not (tmp_path / "m.csv").exists()


@pytest.fixture(scope="module")
def arm_calibration(tmp_path_factory):
    """simulate -> calibrate of the arm on the torso, the chain chosen on the command line."""
    d = tmp_path_factory.mktemp("tree")
    p = run_cli("simulate", "--robot", TREE, *ARM, "--twin", "ur10", "--box=-500,500,400,900,100,700",
                "--poses", "160", "-o", d / "m.csv")
    assert p.returncode == 0, p.stderr
    p = run_cli("calibrate", d / "m.csv", "--robot", TREE, *ARM, "-o", d / "cal.json", "--quiet", "--json")
    assert p.returncode == 0, p.stderr
    (d / "targets.csv").write_text("x_mm,y_mm,z_mm\n0,600,400\n100,700,300\n-200,500,500\n")
    return d, json.loads(p.stdout)


def test_the_calibration_of_a_chosen_chain_records_it_and_pays(arm_calibration):
    d, rep = arm_calibration
    robot = json.loads((d / "cal.json").read_text())["robot"]
    assert (robot["base_link"], robot["tip_link"], robot["dof"]) == ("torso_link", "flange", 6)
    held = rep["holdout"]
    assert held[rep["chosen"]]["mean_mm"] < 0.5 * held["nominal"]["mean_mm"], held


def test_compensate_checks_the_chain_and_runs_on_the_right_one(arm_calibration):
    d, _ = arm_calibration
    ok = run_cli("compensate", d / "cal.json", d / "targets.csv", "--robot", TREE, *ARM, "-o", d / "c.csv")
    assert ok.returncode == 0, ok.stderr
    assert (d / "c.csv").read_text().count("\n3,ok,") == 1
    bad = run_cli("compensate", d / "cal.json", d / "targets.csv", "--robot", TREE, "--tip-link", "flange",
                  "-o", d / "bad.csv")
    assert bad.returncode == 2 and "is of the chain 'torso_link' -> 'flange'" in bad.stderr, bad.stderr
    assert not (d / "bad.csv").exists()
    orphan = run_cli("compensate", d / "cal.json", d / "targets.csv", "--tip-link", "flange", "-o", d / "o.csv")
    assert orphan.returncode == 2 and "give --robot too" in orphan.stderr, orphan.stderr


def test_the_controller_takes_the_chain_and_refuses_another(arm_calibration):
    d, _ = arm_calibration
    base = [str(BIN), "--model", str(d / "cal.json"), "--targets", str(d / "targets.csv"), "--fast"]
    ok = subprocess.run(base + ["--urdf", str(TREE), *ARM], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    rows = [r.split(",") for r in ok.stdout.strip().splitlines()[1:]]
    assert [r[1] for r in rows] == ["ok"] * 3
    # the same commands as elmcal compensate's
    run_cli("compensate", d / "cal.json", d / "targets.csv", "--robot", TREE, *ARM, "-o", d / "py.csv")
    py = [r.split(",") for r in (d / "py.csv").read_text().splitlines() if not r.startswith("#")][1:]
    np.testing.assert_allclose(np.array([r[2:8] for r in rows], float), np.array([r[2:8] for r in py], float),
                               atol=1e-5)
    for links, needle in ((["--tip-link", "camera_link"], "not 'base_footprint' -> 'camera_link'"),
                          ([], "name the tip link")):
        p = subprocess.run(base + ["--urdf", str(TREE), *links], capture_output=True, text=True)
        assert p.returncode == 2 and needle in p.stderr, p.stderr
    p = subprocess.run(base + ["--tip-link", "flange"], capture_output=True, text=True)
    assert p.returncode == 2 and "give --robot or --urdf too" in p.stderr, p.stderr
