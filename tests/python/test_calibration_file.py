"""One calibration model from real measurements to the controller: the IPA figures the
calibration issue asks for, any URDF, the file format (version 2, version 1 still
loading), and the errors a user meets (another robot, a damaged file)."""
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
from elmcal.data import measurements as M

ROOT = Path(__file__).resolve().parents[2]
IPA = ROOT.parent / "shared" / "data" / "ipa_ur10_landgraf2021"
BIN = Path(os.environ.get("ELMCAL_CONTROLLER", ROOT / "build/cpp/cpp/tools/elmcal-controller"))
needs_ipa = pytest.mark.skipif(not IPA.exists(), reason=f"IPA data not found at {IPA}")
needs_ctl = pytest.mark.skipif(not BIN.exists(), reason=f"{BIN} not built (make cpp builds it)")


def run(*a):
    return subprocess.run([sys.executable, "-m", "elmcal", *map(str, a)], capture_output=True, text=True)


@pytest.fixture(scope="module")
def twin_data(tmp_path_factory):
    """A UR10 twin with transmission errors, simulated as a user would, and a URDF of
    the user's own (the UR10 renamed: not a shipped preset)."""
    d = tmp_path_factory.mktemp("ur")
    for args in (("--poses", "1500", "--seed", "1", "-o", d / "id.csv"), ("--poses", "200", "--seed", "2", "-o", d / "val.csv")):
        p = run("simulate", "--robot", "ur10", *args)
        assert p.returncode == 0, p.stderr
    text = (ROOT / "data/robots/ur10.urdf").read_text().replace('robot name="ur10"', 'robot name="my_arm"')
    assert 'name="my_arm"' in text
    (d / "my_arm.urdf").write_text(text)
    p = run("calibrate", d / "id.csv", "--robot", d / "my_arm.urdf", "-o", d / "cal.json", "--quiet", "--json")
    assert p.returncode == 0, p.stderr
    return d


def test_a_users_urdf_is_evaluated_compensated_and_exported(twin_data):
    d = twin_data
    cal = C.Calibration.load(d / "cal.json")
    assert cal.nominal.name == "my_arm" and cal.nominal_urdf_digest not in [
        elmcal.load_robot(n).urdf_digest() for n in elmcal.preset_names()]
    p = run("evaluate", d / "cal.json", d / "val.csv", "--json")
    assert p.returncode == 0, p.stderr
    ev = json.loads(p.stdout)
    assert ev["after"]["mean_mm"] < 0.3 * ev["before"]["mean_mm"]
    p = run("compensate", d / "cal.json", d / "val.csv", "-o", d / "cmd.csv", "--robot", d / "my_arm.urdf", "--json")
    assert p.returncode == 0, p.stderr
    cmd = M.read_commands(d / "cmd.csv")
    assert cmd["joints"].shape == (200, 6) and len(cmd["status"]) == 200
    p = run("export-pdl", d / "cal.json", d / "val.csv", "-o", d / "p.pdl")  # my_arm is no Comau: asked for
    assert p.returncode == 2 and "neither a Comau nor a UR" in p.stderr and not (d / "p.pdl").exists(), p.stderr
    p = run("export", d / "cal.json", d / "val.csv", "-o", d / "p.pdl", "--format", "pdl2")
    assert p.returncode == 0, p.stderr
    assert (d / "p.pdl").read_text().count("JNT(wr_JointPos[") == 200
    p = run("export", d / "cal.json", d / "val.csv", "-o", d / "p.csv")  # its own: the joint CSV
    assert p.returncode == 0 and np.degrees(M.read_commands(d / "p.csv")["joints"]).shape == (200, 6), p.stderr


def test_another_robot_is_named_and_nothing_is_written(twin_data):
    d = twin_data
    p = run("compensate", d / "cal.json", d / "val.csv", "-o", d / "never.csv", "--robot", "ur10")
    assert p.returncode == 2 and "belongs to robot 'my_arm'" in p.stderr and "not to 'ur10'" in p.stderr
    assert not (d / "never.csv").exists()


@needs_ctl
def test_controller_runs_a_calibration_and_agrees_with_python(twin_data):
    d = twin_data
    data = M.read(d / "val.csv")
    # targets in the calibration's measurement frame: the twin's measured points, with seeds
    cal = C.Calibration.load(d / "cal.json")
    Q = data["joints"]
    T = cal.T_meas_base @ cal.nominal.with_tool(cal.T_tip_tool).fk(Q)
    E = np.array([elmcal.control.comau.transform_to_pos(t)[3:] for t in T])
    M.write(d / "targets.csv", xyz_mm=data["measured_mm"], orientation_deg=E, joints=data["joints"])
    p = subprocess.run([str(BIN), "--model", str(d / "cal.json"), "--targets", str(d / "targets.csv"), "--fast",
                        "--output", str(d / "ctl.csv"), "--json"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["status"].get("ok", 0) >= 195
    rows = [l.split(",") for l in (d / "ctl.csv").read_text().splitlines()[1:]]
    ctl_q = np.array([[float(v) for v in r[2:8]] for r in rows if r[1] == "ok"])
    # the same targets through the Python API (the same C++ engine), each seeded the same way
    out = [K.compensate(cal, data["measured_mm"][i:i + 1], E[i], seed_q=Q[i]) for i in range(len(Q))]
    py_q = np.array([np.degrees(o["joints"])[0] for o in out if o["status"][0] == "ok"])
    assert ctl_q.shape == py_q.shape
    assert np.abs(ctl_q - py_q).max() < 2e-6  # the controller prints 6 decimals
    # and with another robot the controller refuses to start
    p = subprocess.run([str(BIN), "--model", str(d / "cal.json"), "--robot", "ns12-185", "--targets",
                        str(d / "targets.csv")], capture_output=True, text=True)
    assert p.returncode == 2 and "belongs to robot 'my_arm'" in p.stderr


def test_damaged_and_old_files(twin_data, tmp_path):
    d = twin_data
    text = (d / "cal.json").read_text()
    (tmp_path / "cut.json").write_text(text[: len(text) // 3])
    p = run("compensate", tmp_path / "cut.json", d / "val.csv", "-o", tmp_path / "never.csv")
    assert p.returncode == 2 and "not valid JSON (truncated or corrupt)" in p.stderr
    assert not (tmp_path / "never.csv").exists()
    j = json.loads(text)
    j["joint_errors"]["joints"][0]["sin_rad"] = j["joint_errors"]["joints"][0]["sin_rad"][:-1]
    (tmp_path / "edited.json").write_text(json.dumps(j))
    p = run("evaluate", tmp_path / "edited.json", d / "val.csv")
    assert p.returncode == 2 and "joint_errors.joints[0].sin_rad" in p.stderr and "Traceback" not in p.stderr
    # version 1 (the Python calibrate of elmcal 0.1): loads as the calibrated chain + registration
    ur10 = elmcal.load_robot("ur10")
    v1 = {"format": "elmcal-calibration", "version": 1, "kind": "kinematic",
          "robot": {"name": "ur10", "nominal_urdf_digest": ur10.urdf_digest(), "calibrated_urdf": ur10.urdf},
          "registration": {"T_meas_base": np.eye(4).tolist(), "p_tip_mm": [0, 0, 100]},
          "residual": None, "domain": None}
    (tmp_path / "v1.json").write_text(json.dumps(v1))
    old = C.Calibration.load(tmp_path / "v1.json")
    q = np.zeros((1, 6))
    np.testing.assert_allclose(old.predict(q)[0], ur10.fk_chain(q)[0][:3, :3] @ [0, 0, 0.1] + ur10.fk_chain(q)[0][:3, 3],
                               atol=1e-12)
    v1["residual"] = {"type": "jacobian"}
    (tmp_path / "v1j.json").write_text(json.dumps(v1))
    with pytest.raises(elmcal.InputError, match="re-run elmcal calibrate"):
        C.Calibration.load(tmp_path / "v1j.json")


@needs_ipa
def test_ipa_within_and_across_series(ipa_series, ipa_calibrated):
    """The issue's figures: held-out every 4th pose within A <= 0.12 mm, within B <= 0.16 mm;
    across set-ups (--reregister 31) never worse than kinematic identification alone."""
    d, s = ipa_series
    rep, after = {}, {}
    for k in ("A", "B"):
        for name in ("cal", "kin"):
            rep[name + k] = json.loads(ipa_calibrated[(k, name)][1].stdout)
    assert rep["calA"]["holdout"][rep["calA"]["chosen"]]["mean_mm"] <= 0.12
    assert rep["calB"]["holdout"][rep["calB"]["chosen"]]["mean_mm"] <= 0.16
    for cal, other in (("A", "B"), ("B", "A")):
        for name in ("cal", "kin"):
            p = run("evaluate", ipa_calibrated[(cal, name)][0], s[other], "--reregister", "31", "--json")
            assert p.returncode == 0, p.stderr
            after[name + cal] = json.loads(p.stdout)["after"]["mean_mm"]
        assert after["cal" + cal] <= after["kin" + cal], after
