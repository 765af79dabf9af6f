"""The compensator in a real cell: targets without seeds land in the configurations the calibration
covers (IPA Series A), every answer comes with a status and only executable ones carry joints,
hard targets are answered (not searched for milliseconds), any number of joints (a 7-axis arm in
closed loop), and `compensate` and `elmcal-controller` give the same joints (one engine, one set
of rules)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import elmcal
from elmcal import calibration as C
from elmcal.control import compensation as K
from elmcal import core
from elmcal.data import measurements as M
from elmcal.control import cell as cells
from elmcal.twin import simulation
from elmcal.twin import Twin

from conftest import IPA

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("ELMCAL_CONTROLLER", ROOT / "build/cpp/cpp/tools/elmcal-controller"))
needs_ctl = pytest.mark.skipif(not BIN.exists(), reason=f"{BIN} not built (make cpp builds it)")
needs_ipa = pytest.mark.skipif(not IPA.exists(), reason=f"IPA data not found at {IPA}")


def run(*a):
    return subprocess.run([sys.executable, "-m", "elmcal", *map(str, a)], capture_output=True, text=True)


def ctl(*a):
    return subprocess.run([str(BIN), *map(str, a)], capture_output=True, text=True)


def in_base_frame(cal):
    cell = cal.cell
    cell.targets_in_measurement_frame = False
    cell.T_base_uframe = np.eye(4)
    return cal.with_cell(cell)


@pytest.fixture(scope="module")
def series_a(ipa_series, ipa_calibrated, tmp_path_factory):
    """Series A calibrated (the session's calibration), targets in the robot's base frame, and every
    50th commanded pose of A as a robot program would give them."""
    _, files = ipa_series
    d = M.read(files["A"])
    Q = d["joints"]
    cal = core.Calibration.load(ipa_calibrated[("A", "cal")][0])
    path = tmp_path_factory.mktemp("a") / "calA.json"
    in_base_frame(cal).save(str(path))
    idx = np.arange(0, len(Q), 50)
    return core.Calibration.load(str(path)), path, d, idx


@needs_ipa
def test_a_robot_programs_poses_land_in_the_configurations_the_calibration_covers(series_a):
    cal, _, d, idx = series_a
    X, O, Q = d["xyz_mm"][idx], d["orientation_deg"][idx], d["joints"][idx]
    free = K.compensate(cal, X, O)
    ok = free["status"].count("ok") / len(idx)
    assert ok >= 0.95, {s: free["status"].count(s) for s in set(free["status"])}
    seeded = K.compensate(cal, X, O, seed_q=Q)
    assert seeded["status"].count("ok") / len(idx) >= 0.99
    # ok means inside the calibration's coverage where the command lands
    good = [i for i, s in enumerate(free["status"]) if s == "ok"]
    assert all(cal.in_domain(free["joints"][good]))


@needs_ipa
def test_a_status_without_joints_carries_none(series_a):
    cal, _, d, idx = series_a
    X = np.vstack([d["xyz_mm"][idx[1:6]], [[5000.0, 0.0, 500.0], [1e5, 0.0, 0.0]]])  # (pose 0: the stretched home)
    out = K.compensate(cal, X, np.vstack([d["orientation_deg"][idx[1:6]], [[0, 180, 0]] * 2]))
    assert out["status"][-2:] == ["unreachable", "unreachable"]
    assert np.isnan(np.degrees(out["joints"])[-2:]).all() and not np.isnan(np.degrees(out["joints"])[:5]).any()
    assert list(out["executable"]) == [True] * 5 + [False] * 2


@needs_ipa
@needs_ctl
def test_compensate_and_the_controller_give_the_same_joints(series_a, tmp_path):
    cal, path, d, idx = series_a
    sel = idx[1:61]
    Q = np.degrees(d["joints"])[sel]
    far = [[5000.0, 0.0, 500.0]]
    for name, orient, seeds in (("full", True, False), ("seeded", True, True), ("position_seeded", False, True),
                                ("position", False, False)):
        cols = dict(xyz_mm=np.vstack([d["xyz_mm"][sel], far]))
        if orient:
            cols["orientation_deg"] = np.vstack([d["orientation_deg"][sel], [[0, 180, 0]]])
        if seeds:
            cols["joints"] = np.radians(np.vstack([Q, Q[-1:]]))
        targets = tmp_path / f"{name}.csv"
        M.write(targets, pose=list(range(1, len(sel) + 2)), **cols)
        p = run("compensate", path, targets, "-o", tmp_path / f"{name}_py.csv")
        assert p.returncode == 0, p.stderr
        py = M.read_commands(tmp_path / f"{name}_py.csv")
        p = ctl("--model", path, "--targets", targets, "--fast", "--output", tmp_path / f"{name}_ctl.csv")
        assert p.returncode == 0, p.stderr
        rows = [r.split(",") for r in (tmp_path / f"{name}_ctl.csv").read_text().splitlines()[1:]]
        assert [r[1] for r in rows] == py["status"], name
        assert rows[-1][1] == "unreachable" and rows[-1][2:8] == [""] * 6  # no joints to execute
        q_ctl = np.array([[float(v) if v else np.nan for v in r[2:8]] for r in rows])
        np.testing.assert_allclose(q_ctl, np.degrees(py["joints"]), atol=2e-6, equal_nan=True, err_msg=name)
    # position-only targets with seeds keep the seeds' orientation (no flipped wrist)
    q_ps = np.degrees(M.read_commands(tmp_path / "position_seeded_py.csv")["joints"])[:-1]
    assert np.abs(q_ps[:, 3:] - Q[:, 3:]).max() < 10.0


@needs_ctl
@pytest.mark.parametrize("cnfg,message", [("QQQ", "unknown character 'Q'"), ("T4:99999999999", "out of range")])
def test_the_controller_names_a_bad_cnfg(tmp_path, cnfg, message):
    (tmp_path / "t.csv").write_text("1354,-18,764\n")
    p = run("simulate", "--twin", "thesis", "--poses", "60", "-o", tmp_path / "id.csv")
    assert p.returncode == 0
    assert run("fit", tmp_path / "id.csv", "-o", tmp_path / "m.json", "--robot", "ns12-185").returncode == 0
    p = ctl("--model", tmp_path / "m.json", "--targets", tmp_path / "t.csv", "--cnfg", cnfg, "--fast")
    assert p.returncode == 2 and "--cnfg" in p.stderr and message in p.stderr


@needs_ctl
def test_the_controller_refuses_to_write_over_its_inputs(tmp_path):
    p = run("simulate", "--twin", "thesis", "--poses", "60", "-o", tmp_path / "id.csv")
    assert run("fit", tmp_path / "id.csv", "-o", tmp_path / "m.json", "--robot", "ns12-185").returncode == 0
    for which in ("m.json", "id.csv"):
        before = (tmp_path / which).read_bytes()
        p = ctl("--model", tmp_path / "m.json", "--targets", tmp_path / "id.csv", "--fast", "--output", tmp_path / which)
        assert p.returncode == 2 and "is the input" in p.stderr and (tmp_path / which).read_bytes() == before


# --- 7 joints ----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def wam(tmp_path_factory):
    """A 7-axis twin (wam7) calibrated, and validation targets measured on it."""
    d = tmp_path_factory.mktemp("wam")
    robot = elmcal.load_robot("wam7")
    T = np.eye(4)
    T[:3, 3] = [0.12, 0.0, 0.08]
    defaults = cells.cell_defaults("wam7")
    cell = cells.Cell(robot.with_tool(T), defaults["uframe"], "", defaults["orientation"], defaults["home_deg"])
    twin = Twin.from_preset("wam7", robot.with_tool(T), seed=1)
    s = simulation.simulate(cell, twin, 1500, defaults["box"], seed=1)
    cal, rep = C.calibrate_mm(robot, s["joints"], s["measured_mm"], (120, 0, 80),
                              kinds=("nominal", "kinematic", "joint_harmonics"))  # what lands at the noise
    cal.save(str(d / "cal.json"))  # targets in the measurement frame (the twin's world, registered)
    v = simulation.simulate(cell, twin, 120, defaults["box"], seed=7)
    M.write(d / "targets.csv", xyz_mm=v["measured_mm"], orientation_deg=v["orientation_deg"], joints=v["joints"])
    return d, cal, twin, v


def test_a_seven_joint_calibration_compensates_in_closed_loop(wam):
    d, cal, twin, v = wam
    assert cal.dof == 7
    targets = v["measured_mm"]  # reachable points, where the real arm went: land on them
    out = K.compensate(cal, targets, v["orientation_deg"], seed_q=v["joints"])
    ok = np.array([s in ("ok", "outside_domain", "clamped") for s in out["status"]])
    assert ok.mean() > 0.95, out["status"]
    landed = twin.measure(out["joints"][ok], noise=False) * 1000.0
    err = np.linalg.norm(landed - targets[ok], axis=1)
    noise_mean = 1.596 * 0.5 * (10 + 5 * 2.5) * 1e-3  # mean norm of the tracker noise [mm] (sigma per axis)
    assert err.mean() < 2.0 * noise_mean, err.mean()
    # without it, the nominal robot's own IK of the targets misses by far more
    robot = cal.nominal.with_tool(cal.T_tip_tool)
    ik = core.NumericIK(robot)
    Tm = np.linalg.inv(cal.T_meas_base)
    Qn = []
    for x, o, q in zip(targets[ok], v["orientation_deg"][ok], v["joints"][ok]):
        r = ik.solve(Tm @ elmcal.control.comau.pos_to_transform(*x, *o), q)
        Qn.append(r.q)
    plain = np.linalg.norm(twin.measure(np.array(Qn), noise=False) * 1000.0 - targets[ok], axis=1).mean()
    assert plain > 5 * err.mean(), (plain, err.mean())


@needs_ctl
def test_a_seven_joint_calibration_runs_in_compensate_and_the_controller(wam):
    d, cal, _, v = wam
    n = len(v["measured_mm"])
    p = run("compensate", d / "cal.json", d / "targets.csv", "-o", d / "py.csv", "--json")
    assert p.returncode == 0, p.stderr
    py = M.read_commands(d / "py.csv")
    assert py["joints"].shape == (n, 7)
    p = ctl("--model", d / "cal.json", "--targets", d / "targets.csv", "--fast", "--output", d / "ctl.csv", "--json")
    assert p.returncode == 0, p.stderr
    stats = json.loads(p.stdout)
    assert stats["cycles"] == n and stats["status"].get("ok", 0) + stats["status"].get("outside_domain", 0) > 0.95 * n
    cpp = M.read_commands(d / "ctl.csv")  # one commands format, the controller's with its timing
    assert cpp["pose"] == py["pose"] and cpp["status"] == py["status"]
    np.testing.assert_allclose(np.degrees(cpp["joints"]), np.degrees(py["joints"]), atol=2e-6, equal_nan=True)
    np.testing.assert_allclose(cpp["xyz_mm"], py["xyz_mm"], atol=2e-5, equal_nan=True)
