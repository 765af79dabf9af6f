"""Measurement planning (`elmcal plan`, elmcal.control.planning, core.plan_poses): the planned poses
calibrate at least as well as twice as many random ones, the prediction holds within a stated
factor, the outputs are what a cell runs, and bad input is named with nothing written."""
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

import elmcal
from elmcal import calibration as C
from elmcal import core
from elmcal.control import planning
from elmcal.data import measurements as M
from elmcal.control.cell import cell_of
from elmcal.twin import Twin

UR10_URDF = elmcal.preset_path("ur10")


def run(*args, **kw):
    return subprocess.run([sys.executable, "-m", "elmcal", *map(str, args)], capture_output=True, text=True, **kw)


def rms(E):
    return float(np.sqrt((np.linalg.norm(E, axis=1) ** 2).mean()))


@pytest.fixture(scope="module")
def ur10_cell():
    cell, box, _ = cell_of("ur10", box=None)
    twin = Twin.from_preset("ur10", cell.robot, seed=3)
    pool = planning.sample_pool(cell, 1500, box, seed=1)
    val = planning.sample_pool(cell, 600, box, seed=2)
    P = cell.to_uframe_mm(twin.measure(pool))
    Pv = cell.to_uframe_mm(twin.measure(val))
    return cell, pool, P, val, Pv


def test_planned_n_beats_random_2n_on_a_twin(ur10_cell):
    """The issue's claim on a twin (UR10 with gear harmonics, tracker noise): the kinematic
    calibration of N planned poses is at least as accurate on fresh poses as that of 2N random ones."""
    cell, pool, P, val, Pv = ur10_cell
    tool = (0.0, 0.0, 0.0)
    r = planning.plan(cell, pool, tool, core.PlanOptions(poses=45))
    sel = np.asarray(r.selected, int)
    assert len(sel) == 45 and len(set(sel)) == 45

    def err(idx):
        cal = C.fit_candidate(cell.robot, pool[idx], P[idx], "kinematic", tool)
        return rms(Pv - C.predict_mm(cal, val))

    planned = err(sel)
    rng = np.random.default_rng(5)
    random_n = np.mean([err(rng.choice(len(pool), 45, replace=False)) for _ in range(5)])
    random_2n = np.mean([err(rng.choice(len(pool), 90, replace=False)) for _ in range(5)])
    assert planned < random_n
    assert planned <= random_2n, (planned, random_2n, random_n)


def test_prediction_within_a_factor_of_what_the_calibration_reaches(ur10_cell):
    """plan's expected error as measured, with the noise the kinematic model leaves (estimated on
    another set of poses), against the kinematic calibration of the planned poses: within 1.5x."""
    cell, pool, P, val, Pv = ur10_cell
    other = C.fit_candidate(cell.robot, val, Pv, "kinematic", (0, 0, 0))
    sigma_mm = rms(Pv - C.predict_mm(other, val)) / np.sqrt(3)
    for n in (40, 120):
        r = planning.plan(cell, pool, (0, 0, 0), core.PlanOptions(poses=n, noise_m=sigma_mm / 1e3))
        sel = np.asarray(r.selected, int)
        cal = C.fit_candidate(cell.robot, pool[sel], P[sel], "kinematic", (0, 0, 0))
        reached = rms(Pv - C.predict_mm(cal, val))
        ratio = reached / (r.predicted_measured_rms_m * 1e3)
        assert 1 / 1.5 < ratio < 1.5, (n, reached, r.predicted_measured_rms_m * 1e3)


def test_cli_plan_writes_poses_a_cell_runs(tmp_path):
    out, pdl = tmp_path / "plan.csv", tmp_path / "plan.pdl"
    p = run("plan", "--robot", "ns12-185", "--poses", "60", "--pool-size", "1500", "-o", out, "--pdl", pdl, "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["poses"] == 60 and s["identified"] <= 60 and s["predicted_rms_mm"] > 0
    assert s["predicted_measured_rms_mm"] > s["predicted_rms_mm"]
    assert all(c["covered"] <= c["cells"] for c in s["coverage"]) and len(s["coverage"]) == 6
    d = M.read(out)
    assert d["joints"].shape == (60, 6) and "measured_mm" not in d
    robot = elmcal.load_robot("ns12-185")
    assert all(robot.within_limits(q) for q in d["joints"])
    box = np.array((800.0, 1400.0, -600.0, 399.0, 312.0, 1311.0))  # the NS 12-1.85's default volume
    assert np.all((d["xyz_mm"] >= box[0::2] - 1e-3) & (d["xyz_mm"] <= box[1::2] + 1e-3))
    # the commanded pose is the FK of the joints in the user frame (the thesis's +30 deg about Z)
    cell, _, _ = cell_of("ns12-185")
    T = planning.tcp_poses(cell, d["joints"])
    assert np.allclose(T[:, :3, 3] * 1000, d["xyz_mm"], atol=1e-5)
    text = pdl.read_text()
    assert "ARRAY[60] OF JOINTPOS" in text and text.count("  JNT(wr_JointPos[") == 60
    assert "$UFRAME := POS(0, 0, 0, 30, 0, 0, '')" in text  # the thesis's frame (e2 = 0: all of the turn in e1)
    assert "'W')" in text or "'')" in text  # the configuration of each pose
    # the plan is the measurement CSV calibrate reads once measured
    twin = Twin.from_preset("realistic", cell.robot, seed=1)
    meas = tmp_path / "measured.csv"
    M.write(meas, joints=d["joints"], xyz_mm=d["xyz_mm"], orientation_deg=d["orientation_deg"],
            measured_mm=cell.to_uframe_mm(twin.measure(d["joints"])))
    p = run("calibrate", meas, "--robot", "ns12-185", "--candidates", "kinematic", "--quiet", "-o", tmp_path / "c.json")
    assert p.returncode == 0, p.stderr


def test_target_mm_gives_the_fewest_poses(tmp_path):
    out = tmp_path / "p.csv"
    p = run("plan", "--robot", "ur10", "--poses", "80", "--pool-size", "1000", "-o", out, "--json")
    assert p.returncode == 0, p.stderr
    at80 = json.loads(p.stdout)["predicted_rms_mm"]
    p = run("plan", "--robot", "ur10", "--target-mm", f"{at80 * 1.0001:.6f}", "--pool-size", "1000", "-o", out, "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["poses"] <= 80 and s["predicted_rms_mm"] <= at80 * 1.0001
    p = run("plan", "--robot", "ur10", "--target-mm", "0.000001", "--pool-size", "300", "-o", tmp_path / "q.csv")
    assert p.returncode == 2 and "no plan of up to" in p.stderr and not (tmp_path / "q.csv").exists()


def test_pool_file_seven_joints_and_user_urdf(tmp_path):
    # a 7-joint arm from its preset, a pool file of its configurations
    cell, box, _ = cell_of("wam7", box=None)
    Q = planning.sample_pool(cell, 800, box, seed=4)
    pool = tmp_path / "pool.csv"
    M.write(pool, joints=Q, pose=np.arange(101, 101 + len(Q)))
    out = tmp_path / "plan7.csv"
    p = run("plan", "--robot", "wam7", "--pool", pool, "--poses", "70", "-o", out, "--json")
    assert p.returncode == 0, p.stderr
    d = M.read(out)
    assert d["joints"].shape == (70, 7)
    ids = set(int(x) for x in d["pose"])
    assert ids <= set(range(101, 901))  # the pool's own pose ids
    # a user's URDF (no default volume: the joint space), a tracker in the cell
    urdf = tmp_path / "my_arm.urdf"
    shutil.copy(UR10_URDF, urdf)
    p = run("plan", "--robot", urdf, "--poses", "50", "--pool-size", "2000", "--tracker", "0,2500,500",
            "--cone", "60", "-o", tmp_path / "u.csv", "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["visible"] < s["pool"] and s["poses"] == 50


@pytest.mark.parametrize("args, message", [
    (["--poses", "5"], "fewer than the"),
    (["--poses", "400", "--pool-size", "300"], "only 300"),
    (["--poses", "60", "--box", "5000,6000,0,100,0,100"], "lies outside the reach"),
    (["--poses", "60", "--tracker", "0,0,-100000", "--cone", "1"], "visible from the tracker"),
    (["--poses", "0"], "--poses: 0 is out of range"),
    (["--poses", "60", "--noise-mm", "nan"], "--noise-mm"),
])
def test_bad_input_is_named_and_nothing_written(tmp_path, args, message):
    out = tmp_path / "plan.csv"
    p = run("plan", "--robot", "ur10", "--pool-size", "300", *args, "-o", out)
    assert p.returncode == 2, p.stdout
    assert message in p.stderr, p.stderr
    assert "Traceback" not in p.stderr and not out.exists()


def test_bad_pool_files(tmp_path):
    out = tmp_path / "plan.csv"
    empty = tmp_path / "empty.csv"
    empty.write_text("pose,j1_deg,j2_deg,j3_deg,j4_deg,j5_deg,j6_deg\n")
    p = run("plan", "--robot", "ur10", "--pool", empty, "--poses", "40", "-o", out)
    assert p.returncode == 2 and not out.exists() and "Traceback" not in p.stderr
    five = tmp_path / "five.csv"
    M.write(five, joints=np.zeros((50, 5)))
    p = run("plan", "--robot", "ur10", "--pool", five, "--poses", "40", "-o", out)
    assert p.returncode == 2 and "5 joint columns" in p.stderr and not out.exists()
    beyond = tmp_path / "beyond.csv"
    M.write(beyond, joints=np.radians(np.full((50, 6), 400.0)))
    p = run("plan", "--robot", "ur10", "--pool", beyond, "--poses", "40", "-o", out)
    assert p.returncode == 2 and "is outside joint 1's limits" in p.stderr and not out.exists()
    p = run("plan", "--robot", "ur10", "--pool", five, "--poses", "40", "-o", five)
    assert p.returncode == 2 and "is the input" in p.stderr


def test_a_plan_on_a_urdf_without_a_box_keeps_every_link_above_the_floor_and_apart(tmp_path):
    """A user's URDF, no --box: the pool is the joint space, where half the configurations put a
    link under the table and some fold the arm onto itself; the plan has none of them, and says so."""
    import shutil

    from elmcal.control import planning

    shutil.copy(elmcal.preset_path("ur10"), tmp_path / "my_arm.urdf")
    robot = elmcal.load_robot(str(tmp_path / "my_arm.urdf"))
    out = {}
    for floor in ("0", "none"):
        p = run("plan", "--robot", tmp_path / "my_arm.urdf", "--poses", "60", "--pool-size", "3000", "--floor", floor,
                "--seed", "4", "-o", tmp_path / f"p{floor}.csv", "--json")
        assert p.returncode == 0, p.stderr
        out[floor] = (json.loads(p.stdout), M.read(tmp_path / f"p{floor}.csv")["joints"])
    s, Q = out["0"]
    pts = np.asarray(robot.link_points(Q)) * 1000.0
    assert pts[:, 2:, 2].min() >= -1e-6  # every joint origin and the TCP above the base plane
    bad = planning.unsafe(robot, Q)
    assert not bad["floor"].any() and not bad["links"].any()
    assert s["excluded"]["floor"] > 0.3 * s["excluded"]["drawn"] and s["excluded"]["links"] > 0
    # without the floor, the same plan goes through the table: the check is what keeps it out
    _, Qn = out["none"]
    assert planning.unsafe(robot, Qn)["floor"].sum() >= 10


def test_the_capsule_distance_is_the_segments_distance():
    from elmcal.control import planning

    rng = np.random.default_rng(2)
    A0, A1, B0, B1 = (rng.normal(size=(400, 3)) for _ in range(4))
    A1[:40] = A0[:40]  # a point against a segment
    B1[20:60] = B0[20:60]  # and two points
    d = planning._segment_distance(A0, A1, B0, B1)
    t = np.linspace(0, 1, 401)
    brute = np.array([np.linalg.norm((A0[i] + t[:, None] * (A1[i] - A0[i]))[:, None]
                                     - (B0[i] + t[:, None] * (B1[i] - B0[i]))[None], axis=2).min() for i in range(400)])
    assert np.all(d <= brute + 1e-12) and np.max(brute - d) < 5e-3  # exact, the grid a little above


def test_the_promise_states_its_assumption_or_takes_a_previous_calibration_s(tmp_path):
    """`plan` says what it assumes is left unexplained (a conservative level, or a previous calibration's
    kinematic held-out error), and predicts with it what new poses will show as measured."""
    p = run("plan", "--robot", "ur10", "--poses", "40", "--pool-size", "1500", "-o", tmp_path / "p.csv", "--json")
    s = json.loads(p.stdout)
    assert p.returncode == 0 and s["noise_mm"] == pytest.approx(core.PlanOptions().noise_m * 1e3)
    assert "conservative level" in s["noise_source"]
    # with the level dominating, what new poses show is about sqrt(3) x the level (and above the model's share)
    assert s["predicted_measured_rms_mm"] > np.sqrt(3) * s["noise_mm"] > s["predicted_rms_mm"]
    text = run("plan", "--robot", "ur10", "--poses", "40", "--pool-size", "1500", "-o", tmp_path / "p.csv").stdout
    assert "expected on new poses" in text and "assuming 0.2 mm per coordinate" in text
    # a previous calibration's kinematic held-out RMS, per coordinate
    assert run("simulate", "--robot", "ur10", "--poses", "300", "-o", tmp_path / "id.csv", "--quiet").returncode == 0
    assert run("calibrate", tmp_path / "id.csv", "--robot", "ur10", "--quiet", "-o", tmp_path / "c.json").returncode == 0
    kin = json.loads(core.Calibration.load(str(tmp_path / "c.json")).report_json)["holdout"]["kinematic"]["rms_mm"]
    p = run("plan", "--robot", "ur10", "--poses", "40", "--pool-size", "1500", "-o", tmp_path / "p.csv", "--json",
            "--from-calibration", tmp_path / "c.json")
    s = json.loads(p.stdout)
    assert p.returncode == 0 and s["noise_mm"] == pytest.approx(kin / np.sqrt(3)) and "c.json" in s["noise_source"]
    p = run("plan", "--robot", "ur10", "--poses", "40", "-o", tmp_path / "p.csv", "--noise-mm", "0.1",
            "--from-calibration", tmp_path / "c.json")
    assert p.returncode == 2 and "give one" in p.stderr


@pytest.mark.parametrize("cnfg", ["", "W", "E W"])
def test_a_plan_keeps_to_the_ik_branch_asked_for(tmp_path, cnfg):
    """--cnfg on a closed-form arm: every planned pose on that shoulder/elbow/wrist branch."""
    from elmcal import AnalyticIK
    from elmcal.control import comau

    robot = elmcal.load_robot("ns12-185")
    p = run("plan", "--robot", "ns12-185", "--poses", "30", "--pool-size", "600", "--cnfg", cnfg, "-o",
            tmp_path / "p.csv", "--quiet")
    if p.returncode == 2:  # a branch the volume does not hold is named as such, not a box out of reach alone
        assert "pass the checks" in p.stderr or "passes the pool's checks" in p.stderr, p.stderr
        return
    assert p.returncode == 0, p.stderr
    Q = M.read(tmp_path / "p.csv")["joints"]
    ik = AnalyticIK(robot)
    want = comau.parse_cnfg(cnfg).branch()
    assert all(ik.config_of(q).branch() == want for q in Q)


def test_a_plan_keeps_near_a_configuration_on_any_arm(tmp_path):
    near = np.array([90.0, -90.0, 90.0, -90.0, -90.0, 0.0])
    p = run("plan", "--robot", "ur10", "--poses", "30", "--pool-size", "200", "--near", ",".join(map(str, near)),
            "--within", "60", "-o", tmp_path / "p.csv", "--quiet")
    assert p.returncode == 0, p.stderr
    Q = np.degrees(M.read(tmp_path / "p.csv")["joints"])
    assert np.abs(Q - near).max() <= 60.0 + 1e-6
    p = run("plan", "--robot", "ur10", "--poses", "30", "-o", tmp_path / "q.csv", "--cnfg", "W")
    assert p.returncode == 2 and "no closed-form IK branches" in p.stderr and not (tmp_path / "q.csv").exists()
    p = run("plan", "--robot", "ur10", "--poses", "30", "-o", tmp_path / "q.csv", "--near", "1,2,3")
    assert p.returncode == 2 and "--near: 3 joints" in p.stderr


def test_the_reregistered_promise_adds_the_registrations_own_error(ur10_cell):
    """plan --reregister R adds 6 sigma^2 / R to a new pose's mean squared error: what a rigid
    registration fitted on R poses (Kabsch, 6 parameters) leaves, checked by Monte Carlo on an exact
    model (another set-up each trial, R noisy poses, the error at 300 others)."""
    cell, pool, _, val, _ = ur10_cell
    robot = cell.robot
    T0 = np.eye(4)
    T0[:3, 3] = [1500.0, -200.0, 300.0]
    exact = lambda Q, T: (robot.fk_chain(Q)[:, :3, 3] * 1000.0) @ T[:3, :3].T + T[:3, 3]
    cal = C.fit_candidate(robot, pool[:200], exact(pool[:200], T0), "nominal")
    rng = np.random.default_rng(4)
    sigma, R = 0.2, 12
    mse = []
    for _ in range(60):
        T = np.eye(4)
        T[:3, :3] = elmcal.rpy_to_matrix(*rng.uniform(-np.pi, np.pi, 3))
        T[:3, 3] = rng.uniform(-3000, 3000, 3)
        fit = rng.choice(len(val), R, replace=False)
        P_fit = exact(val[fit], T) + rng.normal(0, sigma, (R, 3))
        moved = C.reregistered(cal, val[fit], P_fit)
        ev = np.setdiff1d(np.arange(len(val)), fit)[:300]
        mse.append(np.mean(np.sum((C.predict_mm(moved, val[ev]) - exact(val[ev], T)) ** 2, axis=1)))
    assert np.mean(mse) == pytest.approx(6 * sigma ** 2 / R, rel=0.3)
    r = planning.plan(cell, pool, (0, 0, 0), core.PlanOptions(poses=40, noise_m=sigma / 1e3))
    o = core.PlanOptions(poses=40, noise_m=sigma / 1e3)
    o.reregister_poses = R
    rr = planning.plan(cell, pool, (0, 0, 0), o)
    assert rr.predicted_reregistered_rms_m == pytest.approx(
        np.sqrt(r.predicted_measured_rms_m ** 2 + 6 * (sigma / 1e3) ** 2 / R), rel=1e-9)
    assert r.predicted_reregistered_rms_m == 0.0
