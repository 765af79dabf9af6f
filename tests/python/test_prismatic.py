"""An arm on a linear track (a prismatic joint 1, then the six joints of a UR10): its joint in mm in
every file (jK_mm), the track's offset, scale and tilt recovered by calibrate, the loop closed by
compensate and the controller."""
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import elmcal
from elmcal import InputError
from elmcal.data import measurements as M
from elmcal.twin import Twin
from conftest import preset_on_prismatic, run_cli

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("ELMCAL_CONTROLLER", ROOT / "build/cpp/cpp/tools/elmcal-controller"))
STROKE_M = 2.0
OFFSET_MM, SCALE_PPM = 1.5, 300.0  # the real track's zero and scale
TILT_RPY_DEG = (0.02, -0.03, 0.04)  # the arm sits turned on the carriage: the track's axis 0.05 deg off the arm's x
NOISE_UM = 10.0


def track_urdf(path: Path) -> Path:
    """The UR10 preset on a carriage: rail -> track (prismatic along x, 0..2 m) -> carriage -> base_link."""
    return preset_on_prismatic("ur10", path, "ur10_on_track", "track", "rail", "carriage", (1, 0, 0), STROKE_M,
                               (0, 0, 0), "mount", (0, 0, 0.3), 1.0)


def twin_of(robot, seed):
    cfg = {"geometry": {"track": {"zero_offset_mm": OFFSET_MM, "scale_ppm": SCALE_PPM},
                        "shoulder_pan_joint": {"origin_rpy_deg": list(TILT_RPY_DEG)},
                        "elbow_joint": {"length_mm": 0.4}, "wrist_2_joint": {"zero_offset_deg": 0.02}},
           "measurement": {"noise_um": NOISE_UM}}
    return Twin(robot, cfg, seed=seed)


def configurations(robot, n, seed):
    """Poses spread over the whole stroke, the arm in front of its base (a tracker's volume per position)."""
    rng = np.random.default_rng(seed)
    q = np.column_stack([rng.uniform(0.0, STROKE_M, n), rng.uniform(-np.pi, np.pi, n), rng.uniform(-2.2, -0.9, n),
                         rng.uniform(0.6, 2.2, n), rng.uniform(-np.pi, np.pi, (n, 3))])
    return q


@pytest.fixture(scope="module")
def track(tmp_path_factory):
    d = tmp_path_factory.mktemp("track")
    urdf = track_urdf(d / "track.urdf")
    robot = elmcal.load_robot(str(urdf))
    tool = np.eye(4)
    tool[2, 3] = 0.1  # the reflector 100 mm off the flange: calibrate finds it
    twin = twin_of(robot.with_tool(tool), seed=1)
    Q = configurations(robot, 400, 1)
    M.write(d / "m.csv", joints=Q, joint_units=M.joint_units(robot), measured_mm=twin.measure(Q) * 1000.0,
            comments=["measured_frame: tracker"])
    p = run_cli("calibrate", d / "m.csv", "--robot", urdf, "-o", d / "cal.json", "--json", "--quiet",
                "--candidates", "nominal,kinematic")
    assert p.returncode == 0, p.stderr
    return d, urdf, robot, twin, json.loads(p.stdout)


def test_the_track_is_a_millimetre_column_everywhere(track):
    d, urdf, robot, _, _ = track
    assert robot.joint_columns[0] == "j1_mm" and robot.joint_columns[1:] == [f"j{i}_deg" for i in range(2, 8)]
    info = run_cli("info", "--robot", urdf, "--json")
    assert info.returncode == 0 and json.loads(info.stdout)["joint_columns"] == robot.joint_columns, info.stderr
    limits = json.loads(info.stdout)
    assert limits["upper_limits_mm"][0] == STROKE_M * 1000 and limits["upper_limits_deg"][0] is None
    assert limits["upper_limits_deg"][1] == 360.0 and limits["upper_limits_mm"][1] is None
    header = next(l for l in (d / "m.csv").read_text().splitlines() if not l.startswith("#"))
    assert header.startswith("pose,j1_mm,j2_deg")
    data = M.read(d / "m.csv")
    assert data["joint_units"][0] == "mm" and 0.0 <= data["joints"][:, 0].min() and data["joints"][:, 0].max() <= STROKE_M
    # the other unit on a joint is refused by name, for reading and for calibrating
    text = (d / "m.csv").read_text().replace("j1_mm", "j1_deg", 1)
    (d / "deg.csv").write_text(text)
    p = run_cli("calibrate", d / "deg.csv", "--robot", urdf, "-o", d / "x.json")
    assert p.returncode == 2 and "column j1_deg: joint 'track'" in p.stderr and "its column is j1_mm" in p.stderr, p.stderr
    with pytest.raises(InputError, match="joint 1 has two columns"):
        (d / "both.csv").write_text("pose,j1_deg,j1_mm,mx_mm,my_mm,mz_mm\n1,0,0,1000,0,0\n")
        M.read(d / "both.csv")
    # a plan writes the track in mm (a 2 m stroke is not "114.6 deg")
    p = run_cli("plan", "--robot", urdf, "--box=-500,2500,400,900,100,700", "--poses", "40", "--pool-size", "300",
                "-o", d / "plan.csv", "--quiet", "--floor", "none")
    assert p.returncode == 0, p.stderr
    plan = M.read(d / "plan.csv")
    assert plan["joint_units"][0] == "mm"
    assert robot.within_limits(plan["joints"][0]), plan["joints"][0]
    # ... and its travel in the joints' own units: the track's in mm, the arm's in deg (coverage: the arm's joints,
    # whose series it plans for)
    p = run_cli("plan", "--robot", urdf, "--box=-500,2500,400,900,100,700", "--poses", "40", "--pool-size", "300",
                "-o", d / "plan.csv", "--quiet", "--floor", "none", "--json")
    s = json.loads(p.stdout)
    Q = plan["joints"]
    hops = np.abs(np.diff(Q, axis=0))
    assert s["travel_mm"] == pytest.approx(hops[:, 0].sum() * 1e3, rel=1e-6)
    assert s["travel_deg"] == pytest.approx(np.degrees(hops[:, 1:].max(axis=1)).sum(), rel=1e-6)
    cov = {c["joint"]: c for c in s["coverage"]}
    assert "track" not in cov and "max_gap_deg" in cov["shoulder_pan_joint"]


def test_calibrate_recovers_the_tracks_offset_scale_and_tilt(track):
    d, _, robot, twin, rep = track
    cal = elmcal.core.Calibration.load(str(d / "cal.json"))
    p = {q.name: q for q in cal.parameters}
    zero, scale = p["track.zero"], p["track.scale"]
    assert zero.identified and scale.identified and scale.unit == "ratio"
    # the offset: a shift along the track at every position is a shift of the registration, of the arm's
    # mount on the carriage and of the zero alike (only the measured point is seen): what the data fix is
    # where the arm's first axis sits at each commanded position, in the measurement frame (the twin's world)
    q = np.zeros(robot.dof)
    for q[0] in (0.0, 1.0, STROKE_M):
        real = twin.real.fk_link(q, "shoulder_link")[:3, 3]
        seen = (cal.T_meas_base @ cal.chain.fk_link(q, "shoulder_link"))[:3, 3]
        assert np.linalg.norm(seen[:2] - real[:2]) * 1e3 < 0.02, (q[0], seen, real)
        # where the nominal robot has it, in the same frame: the offset plus the scale's share of the stroke
        nominal = robot.fk_link(q, "shoulder_link")[:3, 3]
        assert abs((real[0] - nominal[0]) * 1e3 - OFFSET_MM - SCALE_PPM * 1e-3 * q[0]) < 0.01
    assert abs(scale.value * 1e6 - SCALE_PPM) < max(4 * scale.std * 1e6, 10.0), (scale.value, scale.std)
    # the tilt: the track's direction seen from the arm's base, calibrated and real
    def axis_in_arm_base(chain):
        q0, q1 = np.zeros(robot.dof), np.zeros(robot.dof)
        q1[0] = 1.0
        T0, T1 = chain.fk_link(q0, "shoulder_link"), chain.fk_link(q1, "shoulder_link")
        v = T0[:3, :3].T @ (T1[:3, 3] - T0[:3, 3])
        return v / np.linalg.norm(v)
    real, calibrated, nominal = (axis_in_arm_base(c) for c in (twin.real, cal.chain, robot))
    angle = lambda a, b: np.degrees(np.arccos(np.clip(a @ b, -1, 1)))
    tilt = angle(real, nominal)
    assert tilt > 0.045  # the twin's tilt is there
    assert angle(real, calibrated) < 0.1 * tilt, (angle(real, calibrated), tilt)
    held = rep["holdout"]
    assert held["kinematic"]["mean_mm"] < 0.1 * held["nominal"]["mean_mm"], held
    # the report shows the scale in ppm, the track's range in mm
    p = run_cli("report", d / "cal.json", d / "m.csv", "-o", d / "report")
    assert p.returncode == 0, p.stderr
    html = (d / "report" / "report.html").read_text()
    assert "track.scale" in html and "ppm" in html


def test_compensate_and_the_controller_close_the_loop_on_the_track(track):
    d, urdf, robot, twin, _ = track
    cal = elmcal.core.Calibration.load(str(d / "cal.json"))
    Q = configurations(robot, 60, 9)
    targets = twin.measure(Q, noise=False) * 1000.0  # where the real arm went: reachable points, measurement frame
    M.write(d / "targets.csv", xyz_mm=targets, joints=Q, joint_units=M.joint_units(robot),
            orientation_deg=np.array([elmcal.control.comau.transform_to_pos(cal.T_meas_base @ robot.fk(q))[3:] for q in Q]))
    p = run_cli("compensate", d / "cal.json", d / "targets.csv", "-o", d / "py.csv", "--robot", urdf)
    assert p.returncode == 0, p.stderr
    py = M.read_commands(d / "py.csv")
    assert py["joint_units"][0] == "mm" and "j1_mm" in (d / "py.csv").read_text()
    ok = np.array([s in ("ok", "clamped", "outside_domain") for s in py["status"]])
    assert ok.mean() > 0.95, py["status"]
    landed = twin.measure(py["joints"][ok], noise=False) * 1000.0
    err = np.linalg.norm(landed - targets[ok], axis=1)
    noise_mean = 1.596 * NOISE_UM * 1e-3  # mean norm of the identification's measurement noise [mm]
    assert err.mean() < 2.0 * noise_mean, err.mean()
    # the nominal controller's own IK of the same targets (what the robot does without elmcal) misses by mm
    ik, Tm, E = elmcal.core.NumericIK(robot.with_tool(cal.T_tip_tool)), np.linalg.inv(cal.T_meas_base), py["orientation_deg"]
    plain = [ik.solve(Tm @ elmcal.control.comau.pos_to_transform(*x, *o), q).q for x, o, q in zip(targets[ok], E[ok], Q[ok])]
    plain_err = np.linalg.norm(twin.measure(np.array(plain), noise=False) * 1000.0 - targets[ok], axis=1)
    assert plain_err.mean() > 10 * err.mean(), (plain_err.mean(), err.mean())
    # the controller: the same commands from the same file, the track in mm
    ctl = subprocess.run([str(BIN), "--model", str(d / "cal.json"), "--urdf", str(urdf), "--targets",
                          str(d / "targets.csv"), "--fast", "--output", str(d / "ctl.csv")], capture_output=True, text=True)
    assert ctl.returncode == 0, ctl.stderr
    cpp = M.read_commands(d / "ctl.csv")
    assert cpp["joint_units"] == py["joint_units"] and cpp["status"] == py["status"]
    np.testing.assert_allclose(cpp["joints"], py["joints"], atol=1e-7, equal_nan=True)
    # the controller refuses the track's column in degrees
    (d / "deg_targets.csv").write_text((d / "targets.csv").read_text().replace("j1_mm", "j1_deg", 1))
    bad = subprocess.run([str(BIN), "--model", str(d / "cal.json"), "--targets", str(d / "deg_targets.csv"), "--fast"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "joint 1 of the robot is prismatic, its column is 'j1_mm'" in bad.stderr, bad.stderr
