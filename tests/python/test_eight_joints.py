"""An 8-joint arm (a lifting torso, then a 7-joint WAM) measured as a motion-capture system would:
40 planned poses, the marker body's point off the flange unknown, the file in the system's own layout.
The whole chain: plan -> measure -> convert -> calibrate -> evaluate on a later session -> compensate
-> the controller. At 1 mm of noise nothing beyond the registration pays and nothing is applied; at
0.1 mm the kinematic stage does and the loop closes."""
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import elmcal
from elmcal.data import measurements as M
from elmcal.twin import Twin
from conftest import preset_on_prismatic, run_cli

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("ELMCAL_CONTROLLER", ROOT / "build/cpp/cpp/tools/elmcal-controller"))
BOX = "350,700,-350,350,450,900"
TOOL_MM = (30.0, -20.0, 94.0)  # the marker body's point on the flange: not given to calibrate
GEOMETRY = {"lift": {"zero_offset_mm": 2.0, "scale_ppm": 500.0}, "j2": {"origin_rpy_deg": [0.05, 0.0, -0.04]},
            "j3": {"origin_xyz_mm": [0.5, -0.3, 0.2]}, "j4": {"zero_offset_deg": 0.08}, "j5": {"length_mm": 0.6},
            "j6": {"zero_offset_deg": -0.06}}


def lift_urdf(path: Path) -> Path:
    """The WAM preset on a torso that lifts it 0..400 mm: floor -> lift (prismatic z) -> torso -> base_link."""
    return preset_on_prismatic("wam7", path, "wam7_on_lift", "lift", "floor", "torso", (0, 0, 1), 0.4, (0, 0, 0.4),
                               "shoulder_mount", (0.1, 0, 0.2), 0.2)


def mocap_layout(Q, P_m, path: Path):
    """A motion-capture export: ';' separated, decimal commas, the lift in m, the arm in rad, points in m."""
    rows = ["frame;lift_m;" + ";".join(f"q{i}" for i in range(1, 8)) + ";X;Y;Z"]
    rows += [";".join([f"F{i + 1}"] + [f"{v:.9f}".replace(".", ",") for v in (*q, *p)])
             for i, (q, p) in enumerate(zip(Q, P_m))]
    path.write_text("\n".join(rows) + "\n")


COLUMNS = ("pose=frame,j1_mm=lift_m:m," + ",".join(f"j{i + 1}_deg=q{i}:rad" for i in range(1, 8))
           + ",mx_mm=X:m,my_mm=Y:m,mz_mm=Z:m")


def chain(d: Path, noise_um: float) -> dict:
    urdf = lift_urdf(d / "lift8.urdf")
    robot = elmcal.load_robot(str(urdf))
    out = {"robot": robot, "urdf": urdf}
    for name, seed in (("plan", 1), ("later_plan", 2)):  # the session calibrated on, and another day's
        p = run_cli("plan", "--robot", urdf, "--box", BOX, "--poses", 40, "--floor", "none", "--seed", seed,
                    "-o", d / f"{name}.csv", "--quiet")
        assert p.returncode == 0, p.stderr
    tool = np.eye(4)
    tool[:3, 3] = np.array(TOOL_MM) / 1000.0
    twin = Twin(robot.with_tool(tool), {"geometry": GEOMETRY, "measurement": {"noise_um": noise_um}}, seed=3)
    for name, csv in (("plan", "meas.csv"), ("later_plan", "later.csv")):
        Q = M.read(d / f"{name}.csv")["joints"]
        mocap_layout(Q, twin.measure(Q), d / f"{name}_mocap.csv")
        p = run_cli("convert", "--from", "csv", d / f"{name}_mocap.csv", "-o", d / csv, "--columns", COLUMNS)
        assert p.returncode == 0, p.stderr
    p = run_cli("calibrate", d / "meas.csv", "--robot", urdf, "-o", d / "cal.json", "--json", "--quiet")
    assert p.returncode == 0, p.stderr
    out["rep"] = json.loads(p.stdout)
    p = run_cli("evaluate", d / "cal.json", d / "later.csv", "--json")
    assert p.returncode == 0, p.stderr
    out["evaluate"] = json.loads(p.stdout)
    # compensate the later session's points (where the real arm went), seeded by its joints
    later = M.read(d / "later.csv")
    X = twin.measure(later["joints"], noise=False) * 1000.0
    M.write(d / "targets.csv", xyz_mm=X, joints=later["joints"], joint_units=later["joint_units"])
    p = run_cli("compensate", d / "cal.json", d / "targets.csv", "-o", d / "py.csv", "--robot", urdf)
    assert p.returncode == 0, p.stderr
    py = M.read_commands(d / "py.csv")
    ok = np.array([s in ("ok", "clamped", "outside_domain") for s in py["status"]])
    assert ok.mean() > 0.9, py["status"]
    cal = elmcal.core.Calibration.load(str(d / "cal.json"))
    out["landed_mm"] = np.linalg.norm(twin.measure(py["joints"][ok], noise=False) * 1000.0 - X[ok], axis=1).mean()
    ik, Tm = elmcal.core.NumericIK(robot.with_tool(cal.T_tip_tool)), np.linalg.inv(cal.T_meas_base)
    plain = [ik.solve(Tm @ elmcal.control.comau.pos_to_transform(*x, *o), q).q
             for x, o, q in zip(X[ok], py["orientation_deg"][ok], later["joints"][ok])]
    out["plain_mm"] = np.linalg.norm(twin.measure(np.array(plain), noise=False) * 1000.0 - X[ok], axis=1).mean()
    ctl = subprocess.run([str(BIN), "--model", str(d / "cal.json"), "--urdf", str(urdf), "--targets",
                          str(d / "targets.csv"), "--fast", "--output", str(d / "ctl.csv")], capture_output=True, text=True)
    assert ctl.returncode == 0, ctl.stderr
    cpp = M.read_commands(d / "ctl.csv")
    assert cpp["status"] == py["status"] and cpp["joint_units"] == ["mm"] + ["deg"] * 7
    np.testing.assert_allclose(cpp["joints"], py["joints"], atol=1e-7, equal_nan=True)
    return out


@pytest.fixture(scope="module", params=[1000.0, 100.0], ids=["noise 1 mm", "noise 0.1 mm"])
def eight(request, tmp_path_factory):
    return request.param, chain(tmp_path_factory.mktemp("eight"), request.param)


def test_eight_joints_through_the_whole_chain(eight):
    noise_um, r = eight
    rep, ev = r["rep"], r["evaluate"]
    assert r["robot"].dof == 8
    # the registration finds the marker body's point without a start, to about the noise over 30 poses
    assert np.linalg.norm(np.array(rep["tool_point_mm"]) - TOOL_MM) < max(3.0, 0.003 * noise_um), rep["tool_point_mm"]
    held = rep["holdout"]
    assert held[rep["chosen"]]["mean_mm"] <= 1.05 * held["nominal"]["mean_mm"], held  # never worse than registration
    if noise_um >= 1000.0:
        # 66 parameters from 30 poses at 0.5 mm per axis: the registration alone is what the data carry,
        # and the commands are the nominal ones
        assert rep["chosen"] == "nominal", rep["reason"]
        assert abs(r["landed_mm"] - r["plain_mm"]) < 1e-3
    else:
        assert rep["chosen"] != "nominal", rep["reason"]
        assert ev["after"]["mean_mm"] < 0.3 * ev["nominal_registered"]["mean_mm"], ev
        assert r["landed_mm"] < 0.2 * r["plain_mm"], (r["landed_mm"], r["plain_mm"])
