"""Do no harm, round 2: every term bounded over the whole joint space and kept to its domain, a
registration that needs no guess, identification that keeps what pays, the URDF that helps most.
Each on a small twin made for the property."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import elmcal
from elmcal import calibration as C
from elmcal.control import cell as cells
from elmcal import core
from elmcal.twin import simulation
from elmcal.twin import Twin, load_config

from test_extrapolation import assert_no_worse_on_the_other_half, mean_mm, simulate


def ur10_compliant(harmonics=True):
    """A UR10 twin with gear harmonics and joint compliance under its own weight and a 5 kg payload
    (stiffnesses of harmonic drives of its size: it sags up to ~1 mm at full reach)."""
    cfg = dict(load_config("ur10"))
    if not harmonics:
        cfg.pop("transmission")
    cfg["compliance"] = {"stiffness_Nm_per_rad": [4e5, 3e5, 2.5e5, 5e4, 5e4, 5e4], "payload_kg": 5.0,
                         "payload_com_mm": [0.0, 0.0, 100.0],
                         "link_mass_kg": {"upper_arm_link": 12.7, "forearm_link": 4.3, "wrist_1_link": 2.0,
                                          "wrist_2_link": 2.0, "wrist_3_link": 0.6},
                         "link_com_mm": {"upper_arm_link": [0.0, 0.0, 300.0], "forearm_link": [0.0, 0.0, 280.0],
                                         "wrist_1_link": [0.0, 0.0, 0.0], "wrist_2_link": [0.0, 0.0, 0.0],
                                         "wrist_3_link": [0.0, 0.0, 0.0]}}
    return cfg


UR10 = elmcal.load_robot("ur10")
BOX = (-900.0, 900.0, -900.0, 900.0, -300.0, 1000.0)  # wide: the gravity loads vary over the poses


@pytest.fixture(scope="module")
def compliant_twin():
    Q, P, tw = simulate(UR10, ur10_compliant(), 1200, 3, box=BOX)
    return Q, P, tw


# --- every term bounded and kept to its own domain ---------------------------------------------

@pytest.mark.parametrize("half", ["lower", "upper"])
def test_across_gravity_loads_the_chosen_model_is_never_worse_than_kinematic(compliant_twin, half):
    """Calibrated on the poses with joint 2 + joint 3 (the forearm's angle, its gravity load) in one half
    of their range, evaluated on the other half: the chosen model is no worse than its kinematic stage."""
    Q, P, _ = compliant_twin
    rep = assert_no_worse_on_the_other_half(UR10, Q, P, Q[:, 1] + Q[:, 2], half, (0, 0, 0))
    # and within the half it was fitted on, it helps (the twin has compliance and harmonics to find)
    assert rep["cv"][rep["chosen"]]["mean_mm"] < rep["cv"]["kinematic"]["mean_mm"]


def random_configurations(robot, n, seed):
    lo = np.clip(robot.lower_limits, -np.pi, np.pi)
    hi = np.clip(robot.upper_limits, -np.pi, np.pi)
    return lo + (hi - lo) * np.random.default_rng(seed).random((n, robot.dof))


@settings(max_examples=6, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(150, 400))
def test_the_compliance_stays_within_its_bound_over_the_whole_joint_space(compliant_twin, seed, n):
    """For random training subsets, a fitted compliance (if any is chosen) deflects the measured point
    nowhere in the joint space (random configurations within the limits, not the training poses) by
    more than its bound, and its bound is within the physical limit."""
    Q, P, _ = compliant_twin
    rows = np.sort(np.random.default_rng(seed).choice(len(Q), n, replace=False))
    cal, rep = C.calibrate_mm(UR10, Q[rows], P[rows], (0, 0, 0), kinds=("nominal", "kinematic", "compliance"))
    gc = cal.joint_errors.compliance
    if gc.empty:
        return  # nothing chosen: nothing to bound
    o = core.JointErrorOptions()
    reach = sum(np.linalg.norm(s.T_parent_joint[:3, 3]) for s in UR10.segments) + np.linalg.norm(cal.T_tip_tool[:3, 3])
    assert 0 < gc.bound_m <= o.compliance_max_deflection_per_reach * reach * (1 + 1e-9)
    Qs = random_configurations(UR10, 3000, seed)
    dq = cal.joint_errors_at(Qs)  # the compliance alone (no series in this candidate), in full
    chain = cal.chain.with_tool(cal.T_tip_tool)
    defl = np.array([np.linalg.norm(chain.jacobian(q)[:3] @ d) for q, d in zip(Qs, dq)])
    assert defl.max() <= gc.bound_m * (1 + 1e-6), (defl.max(), gc.bound_m)


def test_a_compliance_outside_the_loads_it_saw_fades_to_the_kinematic_stage(compliant_twin):
    """Beyond the deflections it was fitted on (and its fade), the joint-error term is off and the
    calibration predicts what its kinematic stage does; the status says so."""
    Q, P, _ = compliant_twin
    key = Q[:, 1] + Q[:, 2]
    train = key < np.quantile(key, 0.3)
    o = C.options(("kinematic", "compliance"))
    cal = core.fit_candidate(UR10, Q[train], P[train] / 1000.0, "compliance", o)
    if cal.joint_errors.compliance.empty:
        pytest.skip("no compliance fitted on this subset")
    series, uncovered, residual = cal.coverage(Q)
    kin_like = cal.predict(Q, core.DomainPolicy.skip)
    full = cal.predict(Q, core.DomainPolicy.clamp)
    inside = np.array(cal.in_domain(Q))
    assert inside[train].all() and not inside.all()
    # where it is out of its domain, Skip and Clamp differ (the term faded), inside they agree
    assert np.abs(kin_like[inside] - full[inside]).max() < 1e-12
    assert np.abs(kin_like[~inside] - full[~inside]).max() > 1e-6


LEARNED = ("learned", "hybrid", "hybrid_xyz")


def test_a_learned_residual_is_bounded_inside_its_domain(compliant_twin):
    """Every learned candidate reports its largest correction inside its domain (its training inputs and
    points scattered around them) against the largest residual it was fitted on; one that reaches
    beyond residual_max_extrapolation times that is not eligible, with the numbers in its note."""
    Q, P, _ = compliant_twin
    rows = slice(0, 400)
    kinds = ("nominal", "kinematic") + LEARNED
    o = C.options(kinds)
    assert o.residual_max_extrapolation == 3.0  # the default the rule states
    res = core.calibrate(UR10, Q[rows], P[rows] / 1000.0, o)
    cv = C.report_of(res.calibration)["cv"]
    for k in LEARNED:
        peak, fitted = cv[k]["residual_peak_mm"], cv[k]["residual_fitted_mm"]
        assert 0 < fitted and 0 < peak, (k, cv[k])
        over = peak > 3.0 * fitted
        assert over == cv[k]["note"].startswith("not physics: its learned residual"), (k, cv[k])
        if over:
            assert not cv[k]["eligible"]
        assert "residual_peak_mm" not in cv["kinematic"]
    # a bound below what any residual does: none is eligible, and the choice falls to a parent stage
    o.residual_max_extrapolation = 1e-6
    tight = C.report_of(core.calibrate(UR10, Q[rows], P[rows] / 1000.0, o).calibration)
    for k in LEARNED:
        assert not tight["cv"][k]["eligible"] and "times the largest residual" in tight["cv"][k]["note"], tight["cv"][k]
    assert tight["chosen"] in ("nominal", "kinematic")
    o.residual_max_extrapolation = 0.0
    with pytest.raises(elmcal.InputError, match="residual_max_extrapolation"):
        core.calibrate(UR10, Q[rows], P[rows] / 1000.0, o)


# --- a registration that needs no guess -----------------------------------------------------

@pytest.mark.parametrize("robot_name", ["ur10", "wam7"])
@pytest.mark.parametrize("tool", [(0, 0, 150), (0, 0, -30), (120, 0, 40), (0, -90, 60), (-60, 80, 30)])
def test_the_registration_finds_the_tool_point_from_the_default_start(robot_name, tool):
    """Points measured 30-150 mm from the flange along any axis, in a tracker frame far from the base: the
    registration finds the measured point within 0.1 mm starting from 0,0,0 (the flange)."""
    robot = elmcal.load_robot(robot_name)
    rng = np.random.default_rng(7)
    Q = random_configurations(robot, 200, 11)
    T = np.eye(4)
    T[:3, :3] = core.rpy_to_matrix(0.3, -0.2, 2.0)
    T[:3, 3] = [2.0, -1.5, 0.4]
    p = np.asarray(tool, float) / 1000.0
    F = robot.fk_chain(Q)
    P = (np.einsum("nij,j->ni", F[:, :3, :3], p) + F[:, :3, 3]) @ T[:3, :3].T + T[:3, 3]
    P += rng.normal(0.0, 20e-6, P.shape)  # a tracker's noise
    r = core.register_frame(robot, Q, P, np.zeros(3), 0.0)
    assert np.linalg.norm(np.asarray(r.p_tip) - p) < 1e-4, (np.asarray(r.p_tip) * 1000, tool)
    assert r.rms_final_m < 1e-4


@pytest.mark.parametrize("tool", [(0, 0, 150), (120, 0, 40), (0, -90, 60), (100, 100, 0)])
def test_a_noisy_camera_over_a_small_spread_still_finds_the_tool_point(tool):
    """The case that landed in a wrong minimum: a WAM-like twin (its geometric, gear and compliance errors),
    216 poses within +-0.1 rad of a home, 1 mm of noise per axis, the tool 100-150 mm off the flange,
    start 0,0,0. elmcal 0.4 left the point at its start (its standard error beyond the absolute bound: RMS
    10-15 mm); found now within 1.5 mm, the registration at the noise."""
    robot = elmcal.load_robot("wam7")
    t = np.eye(4)
    t[:3, 3] = np.asarray(tool, float) / 1000.0
    cfg = dict(load_config("wam7"))
    cfg["measurement"] = {"noise_um": 2000.0}  # 2 sigma: 1 mm per axis
    tw = Twin(robot.with_tool(t), cfg, seed=3)
    Q = np.array([0.2, 0.6, 0.1, 1.6, 0.1, 0.5, 0.2]) + 0.1 * np.random.default_rng(7).uniform(-1, 1, (216, 7))
    T = np.eye(4)
    T[:3, :3] = core.rpy_to_matrix(0.3, -0.2, 2.5)
    T[:3, 3] = [2.0, -1.5, 0.4]
    P = tw.measure(Q) @ T[:3, :3].T + T[:3, 3]
    r = core.register_frame(robot, Q, P, np.zeros(3), 0.0)
    assert np.linalg.norm(np.asarray(r.p_tip) - t[:3, 3]) < 1.5e-3, np.asarray(r.p_tip) * 1000
    assert r.rms_final_m < 2.5e-3, r.rms_final_m


def test_a_cable_arm_with_a_noisy_camera_calibrates_from_the_default_start():
    """A 7-joint WAM-like twin (cable drives: compliance and pulley harmonics), the measured point 48 mm
    off the flange, 1 mm of measurement noise, 216 poses over the joint space, no tool start: the
    registration lands at the noise (not in a wrong minimum), finds the point, and the chosen model is
    no worse than kinematic on held-out poses."""
    robot = elmcal.load_robot("wam7")
    cfg = dict(load_config("wam7"))
    cfg["measurement"] = {"noise_um": 2000.0}  # 2 sigma: 1 mm per axis
    tool = np.eye(4)
    tool[:3, 3] = [0.0, 0.02, 0.044]
    tw = Twin(robot.with_tool(tool), cfg, seed=5)
    Q = 0.6 * random_configurations(robot, 270, 5)
    T = np.eye(4)
    T[:3, :3] = core.rpy_to_matrix(0.0, 0.1, 1.0)
    T[:3, 3] = [1.5, 0.8, -0.2]
    P = (tw.measure(Q) @ T[:3, :3].T + T[:3, 3]) * 1000.0
    tr, te = np.arange(len(Q)) % 5 != 4, np.arange(len(Q)) % 5 == 4
    cal, rep = C.calibrate_mm(robot, Q[tr], P[tr], (0, 0, 0))
    assert rep["registration_rms_mm"] < 4.0, rep["registration_rms_mm"]  # 1 mm per axis: ~1.7 mm per point
    assert np.linalg.norm(np.asarray(rep["tool_point_mm"]) - [0, 20, 44]) < 3.0, rep["tool_point_mm"]
    kin = C.fit_candidate(robot, Q[tr], P[tr], "kinematic", (0, 0, 0))
    assert mean_mm(P[te] - C.predict_mm(cal, Q[te])) <= mean_mm(P[te] - C.predict_mm(kin, Q[te])) * 1.001


# --- identification that keeps what pays ------------------------------------------------------

SIZE = (1.5, 0.15)


def fr3_like(seed):
    """A 7-joint arm measured by a camera: 90 training poses, 0.7 mm noise per axis, geometric errors of
    a few tenths of a mm and a few hundredths of a degree on every joint."""
    robot = elmcal.load_robot("wam7")
    rng = np.random.default_rng(seed)
    geometry = {n: {"origin_xyz_mm": list(rng.normal(0, SIZE[0], 3)), "origin_rpy_deg": list(rng.normal(0, SIZE[1], 3)),
                    "zero_offset_deg": float(rng.normal(0, SIZE[1]))} for n in robot.joint_names}
    cfg = {"geometry": geometry, "measurement": {"noise_um": 700.0}}
    d = cells.cell_defaults(robot.name)
    cell = cells.Cell(robot, (0,) * 6, "", d["orientation"], d["home_deg"])
    tw = Twin(robot, cfg, seed=seed)
    s = simulation.simulate(cell, tw, 490, d["box"], seed=seed)
    Q, P = s["joints"], s["measured_mm"]
    clean = cell.to_uframe_mm(tw.measure(Q[90:], noise=False))  # where it really went, without the camera's noise
    return robot, Q[:90], P[:90], Q[90:], clean


def test_on_a_small_noisy_set_the_t_ratio_rule_beats_the_absolute_bounds():
    """elmcal 0.4 dropped every joint parameter whose standard error exceeded 0.5 mm / 0.1 deg; on small,
    noisy sets that throws away parameters that lower the predicted error. The t-ratio rule (keep when
    |value| / std > sqrt(2)) gives a lower held-out error of the kinematic stage, in the mean and the
    median over 12 arms (one arm decides nothing: a set this small and noisy scatters by a factor of 2)."""
    new, old = [], []
    for seed in range(1, 13):
        robot, Q, P, Qt, Pt = fr3_like(seed)
        o = C.options(("kinematic",))
        new.append(mean_mm(Pt - C.predict_mm(core.fit_candidate(robot, Q, P / 1000.0, "kinematic", o), Qt)))
        io = o.identification
        io.max_std_m, io.max_std_rad, io.min_t_ratio = 0.5e-3, np.radians(0.1), 0.0
        o.identification = io
        old.append(mean_mm(Pt - C.predict_mm(core.fit_candidate(robot, Q, P / 1000.0, "kinematic", o), Qt)))
    assert np.mean(new) < np.mean(old) and np.median(new) < np.median(old), (new, old)


def test_the_identification_does_not_hang_on_the_last_bits_of_the_joints():
    """Columns that are the same up to rounding (parallel axes' origin translations) pivot by a fixed
    preference, not by rounding: joints that differ in their last bit (a round trip through degrees)
    identify the same parameters with the same values."""
    robot, Q, P, _, _ = fr3_like(3)
    o = C.options(("kinematic",))
    fits = [core.fit_candidate(robot, q, P / 1000.0, "kinematic", o) for q in (Q, np.radians(np.degrees(Q)))]
    sets = [[(p.name, p.value) for p in f.parameters if p.identified] for f in fits]
    assert [n for n, _ in sets[0]] == [n for n, _ in sets[1]]
    np.testing.assert_allclose([v for _, v in sets[0]], [v for _, v in sets[1]], rtol=1e-6, atol=1e-12)


# --- the URDF that helps most ---------------------------------------------------------------

def test_the_urdf_calibrate_writes_is_no_worse_than_a_kinematic_only_calibrations(tmp_path):
    """`calibrate --urdf` writes the kinematic candidate identified alone (not the chosen model's kinematic
    stage, fitted together with joint errors a URDF cannot hold): loaded as the robot and registered on the
    training poses, it is no worse on held-out poses than the URDF of a kinematic-only calibration."""
    import subprocess
    import sys

    from elmcal.data import measurements as M

    Q, P, _ = simulate(UR10, "ur10", 600, 8)
    data = tmp_path / "m.csv"
    M.write(data, joints=Q, measured_mm=P, comments=["measured_frame: tracker"])
    for name, extra in (("all", []), ("kin", ["--candidates", "nominal,kinematic"])):
        p = subprocess.run([sys.executable, "-m", "elmcal", "calibrate", str(data), "--robot", "ur10", "--quiet",
                            "-o", str(tmp_path / f"{name}.json"), "--urdf", str(tmp_path / f"{name}.urdf")] + extra,
                           capture_output=True, text=True)
        assert p.returncode == 0, p.stderr
    assert "identified alone" in (tmp_path / "all.urdf").read_text()
    tr, te = np.arange(len(Q)) % 4 != 3, np.arange(len(Q)) % 4 == 3
    errs = {}
    for name in ("all", "kin"):
        robot = elmcal.load_robot(str(tmp_path / f"{name}.urdf"))
        reg = C.register(robot, Q[tr], P[tr])
        pred = C.points_base(robot, Q[te], np.asarray(reg.p_tip)) @ reg.T_meas_base[:3, :3].T + reg.T_meas_base[:3, 3]
        errs[name] = mean_mm(P[te] - pred * 1000.0)
    assert errs["all"] <= errs["kin"] * 1.001, errs
