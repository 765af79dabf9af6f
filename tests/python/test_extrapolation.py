"""A calibration stays right outside its own data: never worse than the kinematic stage on another
set-up (IPA A -> B, B -> A, at every K) or on blocked splits; a series outside its coverage leaves
exactly the calibration without it; gravity compliance recovers a twin's stiffness; 7-joint arms
get series on every joint; small sets fall back; no parameter is "identified" beyond its bound."""
import json

import numpy as np
import pytest

import elmcal
from elmcal import calibration as C
from elmcal import core
from elmcal.data import measurements as M
from elmcal.control import cell as cells
from elmcal.twin import simulation
from elmcal.twin import Twin

from conftest import IPA

needs_ipa = pytest.mark.skipif(not IPA.exists(), reason=f"IPA data not found at {IPA}")


def rotation(v):
    """The rotation matrix of rotation vector v (Rodrigues)."""
    v = np.asarray(v, float)
    a = np.linalg.norm(v)
    if a == 0:
        return np.eye(3)
    k = v / a
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * Kx + (1 - np.cos(a)) * Kx @ Kx


def mean_mm(E):
    return float(np.linalg.norm(E, axis=1).mean())


def simulate(robot, twin_cfg, n, seed, tool=None, home=None, box=None, orientation=None, uframe=(0,) * 6, cnfg=""):
    r = robot.with_tool(tool) if tool is not None else robot
    d = cells.cell_defaults(robot.name)
    cell = cells.Cell(r, uframe, cnfg, orientation or d["orientation"], home if home is not None else d["home_deg"])
    tw = Twin(r, twin_cfg, seed=seed) if isinstance(twin_cfg, dict) else Twin.from_preset(twin_cfg, r, seed=seed)
    s = simulation.simulate(cell, tw, n, box or d["box"], seed=seed)
    return s["joints"], s["measured_mm"], tw


# --- gravity compliance ------------------------------------------------------------------------

COMPLIANT = {
    "geometry": {"joint3": {"length_mm": 0.8, "zero_offset_deg": 0.01}, "joint5": {"zero_offset_deg": -0.02}},
    "compliance": {"stiffness_Nm_per_rad": [1.0e7, 6.25e5, 3.75e5, 7.5e4, 6.25e4, 3.75e4], "payload_kg": 12.0,
                   "payload_com_mm": [0.0, 0.0, 100.0],
                   "link_mass_kg": {"link2": 45.0, "link3": 30.0, "link4": 20.0, "link5": 6.0, "link6": 1.5},
                   "link_com_mm": {"link2": [0.0, 0.0, 350.0], "link3": [-90.0, 0.0, 60.0], "link4": [0.0, 0.0, 420.0],
                                   "link5": [0.0, 0.0, 40.0], "link6": [0.0, 0.0, 20.0]}},
    "measurement": {"noise_um": 10.0},
}


def test_compliance_recovers_the_stiffness_of_a_twin():
    robot = elmcal.load_robot("ns12-185")
    Q, P, tw = simulate(robot, dict(COMPLIANT), 2500, 1, box=(600, 1500, -800, 800, 0, 1500), orientation=(0, 90, 0),
                        cnfg="W")
    cal, rep = C.calibrate_mm(robot, Q, P, kinds=("nominal", "kinematic", "compliance"))
    assert rep["chosen"] == "compliance", rep["reason"]
    assert rep["cv"]["compliance"]["mean_mm"] < 0.2 * rep["cv"]["kinematic"]["mean_mm"]
    # the model's deflection per unit of the twin's true gravity torque is 1/stiffness
    Qt = Q[::5]
    dq = cal.joint_errors_at(Qt)
    tau = np.array([tw.gravity_torque(q) for q in Qt])
    modelled = {t.joint for t in cal.joint_errors.compliance.terms}
    assert {1, 2} <= modelled and 0 not in modelled  # joint 1's axis is vertical: it carries no torque
    for j in sorted(modelled & set(range(robot.dof))):  # the joints carrying a large gravity torque
        slope = np.polyfit(tau[:, j], dq[:, j], 1)[0]
        assert 1.0 / slope == pytest.approx(tw.stiffness[j], rel=0.10), f"joint {j + 1}"


# --- coverage: a series left out leaves the calibration without it -------------------------------

@pytest.fixture(scope="module")
def ur10_half():
    """A UR10 twin measured with joint 1 in the lower half of its range only, fitted with harmonics
    (the twin's are weak beside its noise: the choice by CV is not what this tests)."""
    robot = elmcal.load_robot("ur10")
    Q, P, _ = simulate(robot, "ur10", 1500, 4)
    lower = Q[:, 0] < np.median(Q[:, 0])
    o = C.options(("joint_harmonics",), harmonics_grid=[8])
    o.blocked_cv = False
    cal = core.fit_candidate(robot, Q[lower], P[lower] / 1000.0, "joint_harmonics", o)
    return robot, Q, P, lower, cal, None


def test_the_term_outside_its_domain_leaves_exactly_the_calibration_without_it(ur10_half):
    """Beyond a series' coverage (and its fade) the joint-error term is off: the calibration predicts what
    the same calibration without the term predicts, its whole correction of the kinematic stage taken off
    (joint parameters, measured point, registration); inside it applies; across the fade it is continuous."""
    robot, Q, P, lower, cal, rep = ur10_half
    assert cal.kind == "joint_harmonics" and cal.joint_errors.joints[0].harmonics >= 0
    h0 = cal.joint_errors.joints[0]
    fade = h0.fade_rad
    assert fade > 0
    beyond = np.array([min(abs(x - c) for iv in h0.coverage_rad for c in iv) > fade or False for x in Q[:, 0]])
    beyond &= ~cal.joint_errors.covers(0, Q[:, 0])
    assert beyond.sum() > 100 and not beyond[lower].any()
    # the same calibration with the term taken out, by hand
    d = json.loads(cal.to_json())
    corr = dict(d["joint_errors"]["correction"])
    assert corr, "the term owns part of the kinematic stage"
    for p in d["kinematics"]["parameters"]:
        for unit in ("m", "rad"):
            if p["name"] in corr and f"value_{unit}" in p:
                p[f"value_{unit}"] -= corr[p["name"]]
    tool = np.array(d["registration"]["T_tip_tool_m"])
    for k, axis in (("tool.x", 0), ("tool.y", 1), ("tool.z", 2)):
        tool[axis, 3] -= corr.get(k, 0.0)
    d["registration"]["T_tip_tool_m"] = tool.tolist()
    # a registration change it owns (files of elmcal 0.4: base.*; the fit now corrects the joint parameters
    # that stand for the mount instead): T_meas_base E^-1 (E: rotation vector base.r*, translation base.*)
    assert any(k.startswith("shoulder_pan_joint.") for k in corr), "the joint errors trade against the mount"
    E = np.eye(4)
    E[:3, :3] = rotation([corr.get(f"base.r{a}", 0.0) for a in "xyz"])
    E[:3, 3] = [corr.get(f"base.{a}", 0.0) for a in "xyz"]
    d["registration"]["T_meas_base_m"] = (np.array(d["registration"]["T_meas_base_m"]) @ np.linalg.inv(E)).tolist()
    d["joint_errors"] = {"margin_rad": d["joint_errors"]["margin_rad"], "joints": [], "compliance": None}
    without = core.Calibration.from_json(json.dumps(d))
    np.testing.assert_allclose(cal.predict(Q[beyond]), without.predict(Q[beyond]), atol=1e-9)
    # inside the coverage the term applies
    inside = lower & cal.joint_errors.covers(0, Q[:, 0])
    assert np.abs(cal.predict(Q[inside]) - without.predict(Q[inside])).max() > 1e-6
    # continuous across the fade: from the edge of the coverage to the end of the fade, no jump
    edge = max(iv[1] for iv in h0.coverage_rad)
    q = np.tile(Q[lower][np.argmax(Q[lower, 0])], (401, 1))
    q[:, 0] = np.linspace(edge - 0.5 * fade, edge + 1.5 * fade, 401)
    p = cal.predict(q)
    step = np.linalg.norm(np.diff(p, axis=0), axis=1).max()
    assert step < 20 * np.linalg.norm(np.diff(without.predict(q), axis=0), axis=1).max() + 1e-7, step


def test_coverage_is_reported_per_joint(ur10_half):
    from elmcal.calibration import evaluation as E

    robot, Q, P, lower, cal, rep = ur10_half
    cov = E.coverage(cal, Q[~lower])
    covered = cal.joint_errors.covers(0, Q[~lower, 0])
    assert cov["joints"]["shoulder_pan_joint"] == pytest.approx(covered.mean()) and covered.mean() < 0.5
    assert cov["series_covered_fraction"] <= covered.mean()
    assert E.coverage(cal, Q[lower])["series_covered_fraction"] == 1.0


# --- 7 joints and small data sets -------------------------------------------------------------

def wam_data(n, seed):
    robot = elmcal.load_robot("wam7")
    T = np.eye(4)
    T[:3, 3] = [0.12, 0.0, 0.08]  # a measured point off the last axis: every joint has a lever
    Q, P, tw = simulate(robot, "wam7", n, seed, tool=T)
    return robot, Q, P


def test_a_seven_joint_arm_gets_a_series_on_every_joint():
    robot, Q, P = wam_data(1200, 1)
    assert robot.dof == 7
    cal, rep = C.calibrate_mm(robot, Q, P, (120, 0, 80))
    assert rep["chosen"].startswith("joint_harmonics"), rep["reason"]
    assert rep["joint_errors"]["joints"] == [1, 2, 3, 4, 5, 6, 7] and rep["joint_errors"]["harmonics"] >= 1
    assert rep["cv"][rep["chosen"]]["mean_mm"] < 0.5 * rep["cv"]["kinematic"]["mean_mm"]


def test_on_a_small_set_the_chosen_model_is_never_worse_than_kinematic():
    robot, Q, P = wam_data(180, 2)
    cal, rep = C.calibrate_mm(robot, Q, P, (120, 0, 80))
    kin = rep["cv"]["kinematic"]
    chosen = rep["cv"][rep["chosen"]]
    assert chosen["mean_mm"] <= kin["mean_mm"] and chosen["blocked_mean_mm"] <= kin["blocked_mean_mm"]
    for kind, s in rep["cv"].items():  # every eligible stage is no worse than the one it builds on
        if s["eligible"] and s["base"]:
            assert s["mean_mm"] <= rep["cv"][s["base"]]["mean_mm"], kind
            assert s["blocked_mean_mm"] <= rep["cv"][s["base"]]["blocked_mean_mm"], kind
    je = rep["joint_errors"]
    assert je["cv_rms_mm"] <= je["cv_rms_none_mm"] and je["blocked_rms_mm"] <= je["blocked_rms_none_mm"]


# --- identification that cannot hide nonsense ---------------------------------------------------

def test_every_identified_parameter_pays_on_the_demo_twin():
    """identify() keeps a joint parameter only where it lowers the predicted error (t = |value| / std above
    sqrt(2), Mallows' Cp), within its physical range; the ones it drops say why."""
    robot = elmcal.load_robot("ur10")
    Q, P, _ = simulate(robot, "ur10", 2000, 1)
    cal, rep = C.calibrate_mm(robot, Q, P, kinds=("nominal", "kinematic"))
    params = C.report_parameters(cal)
    o = core.IdentificationOptions()
    assert o.min_t_ratio == pytest.approx(np.sqrt(2))
    joint = [p for p in params if not p["name"].startswith(("base.", "tool."))]
    for p in joint:
        value, std = (p["value_mm"], p["std_mm"]) if "value_mm" in p else (p["value_deg"], p["std_deg"])
        if p["identified"]:
            assert abs(value) >= o.min_t_ratio * std * (1 - 1e-9), p
            assert abs(value) <= (o.max_abs_length_m * 1e3 if "value_mm" in p else np.degrees(o.max_abs_angle_rad)), p
        if "value_deg" in p:
            assert abs(p["value_deg"]) <= 180.0, p
    dropped = [p for p in joint if not p["identified"] and "predicted error" in p["reason"]]
    assert dropped, "the twin's ideal joints give some parameters nothing to correct"
    for p in dropped:
        assert "t = " in p["reason"] and "< 1.41" in p["reason"], p["reason"]


# --- across set-ups and blocked splits on the IPA data --------------------------------------------

@pytest.fixture(scope="module")
def ipa_data(ipa_series):
    _, files = ipa_series
    out = {}
    for s, f in files.items():
        d = M.read(f)
        out[s] = (d["joints"], d["measured_mm"])
    return out


def rereg_mean(cal, Q, P, n=31):
    fit = np.unique(np.linspace(0, len(Q) - 1, n).astype(int))
    ev = np.setdiff1d(np.arange(len(Q)), fit)
    return mean_mm(P[ev] - C.predict_mm(C.reregistered(cal, Q[fit], P[fit]), Q[ev]))


@pytest.fixture(scope="module")
def kinematic_across(ipa_data):
    """Per direction: the source's poses (a third of A: the tests' time), and the kinematic stage's error on
    the other set-up, re-registered on 31 poses."""
    robot = elmcal.load_robot("ur10")
    out = {}
    for src, dst in (("B", "A"), ("A", "B")):
        Q, P = ipa_data[src]
        if src == "A":
            Q, P = Q[::3], P[::3]
        Qd, Pd = ipa_data[dst]
        out[src] = (Q, P, rereg_mean(C.fit_candidate(robot, Q, P, "kinematic", (0, 0, 109)), Qd, Pd))
    return out


@needs_ipa
@pytest.mark.parametrize("K", [0, 4, 8, 16, 32, 64, 128])
@pytest.mark.parametrize("src,dst", [("B", "A"), ("A", "B")])
def test_no_harmonic_count_is_worse_than_kinematic_on_another_set_up(ipa_data, kinematic_across, src, dst, K):
    robot = elmcal.load_robot("ur10")
    Q, P, kin = kinematic_across[src]
    Qd, Pd = ipa_data[dst]
    o = C.options(("kinematic", "joint_harmonics+compliance"), tool_start_mm=(0, 0, 109), harmonics_grid=[K])
    r = core.calibrate(robot, Q, P / 1000.0, o)
    e = rereg_mean(r.calibration, Qd, Pd)
    assert e <= kin * 1.001, f"K = {K}: {src} -> {dst} {e:.3f} mm, kinematic {kin:.3f} mm ({r.report.reason})"


@needs_ipa
@pytest.mark.parametrize("series,split", [("B", "lower"), ("B", "upper"), ("A", "lower")])
def test_joint_1_halves_are_never_worse_than_kinematic(ipa_data, series, split):
    """Calibrate on one half of joint 1's range, evaluate on the other with the calibration's registration
    (the issue's split of Series A at -131.9 deg: nominal 1.13, kinematic 1.25, the old default 1.23 mm)."""
    robot = elmcal.load_robot("ur10")
    Q, P = ipa_data[series]
    if series == "A":
        Q, P = Q[::3], P[::3]  # a third of A: the test's time
    assert_no_worse_on_the_other_half(robot, Q, P, Q[:, 0], split, (0, 0, 109))


def assert_no_worse_on_the_other_half(robot, Q, P, key, half, tool_mm):
    """Calibrated on the poses whose `key` lies in one half of its range and evaluated on the other with the
    calibration's own registration, the chosen model is no worse than its kinematic stage. Returns the report."""
    train = key < np.median(key) if half == "lower" else key >= np.median(key)
    cal, rep = C.calibrate_mm(robot, Q[train], P[train], tool_mm)
    kin = C.fit_candidate(robot, Q[train], P[train], "kinematic", tool_mm)
    e_cal = mean_mm(P[~train] - C.predict_mm(cal, Q[~train]))
    e_kin = mean_mm(P[~train] - C.predict_mm(kin, Q[~train]))
    assert e_cal <= e_kin * 1.001, f"{half}: chosen '{rep['chosen']}' {e_cal:.4f} mm, kinematic {e_kin:.4f} mm"
    return rep
