import json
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


@pytest.fixture(scope="module")
def ur10():
    return elmcal.load_robot("ur10")


def synthetic(ur10, n=400, seed=0, constant_orientation=False, noise_mm=0.0):
    """A UR10 with known geometric errors, measured by a tracker 3 m away."""
    rng = np.random.default_rng(seed)
    pert = elmcal.GeometricPerturbation({
        "shoulder_lift_joint": elmcal.JointPerturbation(zero_offset=0.002),
        "elbow_joint": elmcal.JointPerturbation(origin_xyz_m=[0.0015, 0, 0.0005], zero_offset=-0.001),
        "wrist_1_joint": elmcal.JointPerturbation(origin_xyz_m=[-0.001, 0, 0], origin_rpy_rad=[0.001, 0, 0]),
    })
    real = ur10.perturbed(pert)
    Q = rng.uniform(-np.pi, np.pi, (n, 6)) * [1, 0.5, 0.7, 1, 0.8, 1]
    if constant_orientation:
        Q[:, 3:] = [-1.0, 1.2, 0.3]
    p_tip = np.array([0.001, -0.002, 0.093])
    T = np.eye(4)
    T[:3, :3] = elmcal.rpy_to_matrix(0.1, -0.05, 2.0)
    T[:3, 3] = [2.5, -1.0, 0.3]
    Pb = C.points_base(real, Q, p_tip)
    P = (Pb @ T[:3, :3].T + T[:3, 3]) * 1000 + rng.normal(0, noise_mm, (n, 3))
    return Q, P, T, p_tip


def test_registration_recovers_tracker_pose_and_point(ur10):
    Q, P, T, p_tip = synthetic(ur10)
    real_robot_registration = C.register(ur10, Q, P, (0, 0, 100))
    # nominal kinematics: the geometric errors remain (~mm), the frame is found to within them
    assert real_robot_registration.rms_final_m < 0.005
    ident = C.identify(ur10, Q, P, real_robot_registration)
    assert ident.rms_final_m < 1e-7            # exact data: the kinematic model explains it all
    # base x/y/rx/rz and tool z trade with joint-1 and wrist origins (reported as not
    # identifiable): the frame and the point are defined only together with the chain,
    # so what is checked is the measured point the whole model predicts
    pred = ident.predict(Q) * 1000
    assert np.abs(pred - P).max() < 1e-3


def test_unidentifiable_parameters_are_named_with_reasons(ur10):
    Q, P, *_ = synthetic(ur10)
    ident = C.identify(ur10, Q, P, C.register(ur10, Q, P, (0, 0, 100)))
    dropped = {p.name: p.reason for p in ident.params if not p.identified}
    assert "base.z" in dropped or "shoulder_pan_joint.origin_z" in dropped
    assert all(("not identifiable" in r or "no effect" in r or "does not lower the predicted error" in r)
               for r in dropped.values()), dropped
    # a noiseless twin: the parameters its perturbation leaves at zero have t-ratios of rounding, and go
    assert ident.rank == sum(p.identified for p in ident.params) and 12 < ident.rank < len(ident.params)
    assert ident.observability_index > 0


def test_constant_orientation_loses_more_parameters(ur10):
    Q, P, *_ = synthetic(ur10)
    Qc, Pc, *_ = synthetic(ur10, constant_orientation=True)
    full = C.identify(ur10, Q, P, C.register(ur10, Q, P, (0, 0, 100)))
    const = C.identify(ur10, Qc, Pc, C.register(ur10, Qc, Pc, (0, 0, 100)))
    assert const.rank < full.rank
    names = {p.name for p in const.params if not p.identified}
    assert any(n.startswith("wrist_3_joint") or n.startswith("tool.") for n in names)


def test_too_few_poses_metres_and_outliers(ur10):
    Q, P, *_ = synthetic(ur10, n=60, noise_mm=0.01)
    with pytest.raises(elmcal.InputError, match="too few"):
        C.register(ur10, Q[:5], P[:5])
    with pytest.raises(elmcal.InputError, match="look like metres"):
        C.register(ur10, Q, P / 1000.0)
    with pytest.raises(elmcal.InputError, match="equations for"):
        elmcal._core.identify(ur10, Q[:10], P[:10] / 1000, np.eye(4), np.zeros(3))
    Po = P.copy()
    Po[[7, 30]] += [[25.0, 0, 0], [0, -18.0, 4.0]]
    plain = C.identify(ur10, Q, Po, C.register(ur10, Q, Po, (0, 0, 100)))
    robust = C.identify(ur10, Q, Po, C.register(ur10, Q, Po, (0, 0, 100), robust=True), robust=True)
    assert {7, 30} <= set(robust.outliers)
    good = np.setdiff1d(np.arange(len(Q)), [7, 30])
    err = lambda r: np.linalg.norm(r.predict(Q[good]) * 1000 - P[good], axis=1).mean()
    assert err(robust) < 0.5 * err(plain)


def test_calibrated_urdf_reproduces_the_calibrated_chain(ur10):
    Q, P, *_ = synthetic(ur10, n=300)
    cal = C.fit_candidate(ur10, Q, P, "kinematic", (0, 0, 100))
    assert any(p.identified and p.name.endswith(".zero") and p.value for p in cal.parameters)  # zero offsets folded
    text = elmcal.core.calibrated_urdf(cal)  # the core writes it
    rob = elmcal.RobotModel.from_urdf_string(text)
    p_tip = cal.T_tip_tool[:3, 3]
    np.testing.assert_allclose(C.points_base(rob, Q, p_tip), C.points_base(cal.chain, Q, p_tip), atol=1e-9)


def test_choice_by_cv_never_picks_worse_and_file_round_trip(ur10, tmp_path):
    Q, P, *_ = synthetic(ur10, n=300, noise_mm=0.02)
    cal, rep = C.calibrate_mm(ur10, Q, P, (0, 0, 100), kinds=("nominal", "kinematic", "learned"), k=3)
    assert rep["chosen"] == min(rep["cv"], key=lambda k: rep["cv"][k]["mean_mm"])
    assert rep["chosen"] == "kinematic"  # pure geometric errors: nothing left to learn
    cal.save(tmp_path / "c.json")
    back = C.Calibration.load(tmp_path / "c.json")
    assert np.array_equal(C.predict_mm(back, Q), C.predict_mm(cal, Q))  # bit-identical after save -> load
    (tmp_path / "t.json").write_text((tmp_path / "c.json").read_text()[:300])
    with pytest.raises(elmcal.InputError, match="not valid JSON"):
        C.Calibration.load(tmp_path / "t.json")


needs_ipa = pytest.mark.skipif(not IPA.exists(), reason=f"IPA data not found at {IPA}")


@pytest.fixture(scope="module")
def series(ipa_series):
    return ipa_series[1]


@needs_ipa
def test_ipa_convert_and_nominal_check(series, ur10):
    A = M.read(series["A"])
    assert len(A["pose"]) == 11911 and A["measured_frame"] == "tracker"
    Q = A["joints"]
    # nominal FK of the commanded joints reproduces the commanded T-Mac points (base_link)
    Tf = ur10.fk(Q)
    d = np.linalg.lstsq(Tf[:, :3, :3].reshape(-1, 3), (A["xyz_mm"] / 1000 - Tf[:, :3, 3]).reshape(-1), rcond=None)[0]
    assert abs(d[2] * 1000 - 109.0) < 0.1                      # T-Mac TCP 109 mm along the flange z
    res = np.linalg.norm(A["xyz_mm"] / 1000 - (Tf[:, :3, 3] + Tf[:, :3, :3] @ d), axis=1) * 1000
    assert res.mean() < 0.2


@needs_ipa
def test_ipa_series_b_within_and_across(series, ur10, tmp_path):
    B = M.read(series["B"])
    Q, P = B["joints"], B["measured_mm"]
    test = np.arange(len(Q)) % 4 == 3
    reg = C.register(ur10, Q[~test], P[~test], (0, 0, 109))
    assert 0.7 < reg.rms_final_m * 1000 < 1.3                 # nominal: ~1 mm
    p_tip = np.asarray(reg.p_tip) * 1000
    assert 85 < p_tip[2] < 100                                 # the measured point is not the 109 mm TCP
    kin = C.fit_candidate(ur10, Q[~test], P[~test], "kinematic", (0, 0, 109))
    e_kin = np.linalg.norm(P[test] - C.predict_mm(kin, Q[test]), axis=1).mean()
    assert e_kin < 0.5
    hyb = C.fit_candidate(ur10, Q[~test], P[~test], "joint_harmonics+learned", (0, 0, 109))
    e_hyb = np.linalg.norm(P[test] - C.predict_mm(hyb, Q[test]), axis=1).mean()
    assert e_hyb < 0.16                                        # the bound within Series B
    # across: Series A joints lie outside the domain the residual was learned in
    A = M.read(series["A"])
    QA = A["joints"][::10]
    assert np.mean(hyb.in_domain(QA)) < 0.05
    hyb.save(tmp_path / "cal.json")
    p = subprocess.run([sys.executable, "-m", "elmcal", "evaluate", str(tmp_path / "cal.json"), str(series["A"]),
                        "--reregister", "31", "--json"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    assert r["n"] == 11911 - 31 and set(r["before"]) == {"mean_mm", "rms_mm", "p95_mm", "max_mm"}
    assert r["after"]["mean_mm"] < r["before"]["mean_mm"]     # the guard keeps the learned part out


def test_compensation_with_a_calibration_lands_on_target(ur10):
    Q, P, T, p_tip = synthetic(ur10, n=400)
    cal = C.fit_candidate(ur10, Q, P, "kinematic", (0, 0, 100))
    # the "real" robot of the synthetic data, and targets for the measured point [mm, base frame]
    real = ur10.perturbed(elmcal.GeometricPerturbation({
        "shoulder_lift_joint": elmcal.JointPerturbation(zero_offset=0.002),
        "elbow_joint": elmcal.JointPerturbation(origin_xyz_m=[0.0015, 0, 0.0005], zero_offset=-0.001),
        "wrist_1_joint": elmcal.JointPerturbation(origin_xyz_m=[-0.001, 0, 0], origin_rpy_rad=[0.001, 0, 0])}))
    to_meas = lambda p_base_mm: p_base_mm @ T[:3, :3].T + T[:3, 3] * 1000
    targets = to_meas(np.array([[600.0, -300, 500], [-500, 400, 700], [300, 800, 200]]))  # tracker frame
    seed = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0])
    out = K.compensate(cal, targets, (0, 180, 0), seed)
    assert out["status"] == ["ok"] * 3 and (out["iterations"] > 1).all()
    landed = to_meas(C.points_base(real, out["joints"], p_tip) * 1000)
    assert np.linalg.norm(landed - targets, axis=1).max() < 0.01
    # uncompensated: the nominal robot, registered, misses by about a millimetre or more
    nominal = C.fit_candidate(ur10, Q, P, "nominal", (0, 0, 100))
    plain = K.compensate(nominal, targets, (0, 180, 0), seed, options=elmcal._core.CompensatorOptions(max_iterations=1))
    missed = to_meas(C.points_base(real, plain["joints"], p_tip) * 1000)
    assert np.linalg.norm(missed - targets, axis=1).min() > 0.5
