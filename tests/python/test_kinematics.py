import numpy as np
import pytest

import elmcal
from elmcal.control import comau
from elmcal.twin import thesis


def random_q(robot, n, rng):
    lo = np.maximum(robot.lower_limits, -np.pi)
    hi = np.minimum(robot.upper_limits, np.pi)
    return rng.uniform(lo, hi, size=(n, robot.dof))


def test_presets_load_by_name(ns12):
    assert "ns12-185" in elmcal.preset_names()
    assert ns12.dof == 6
    assert ns12.joint_names == [f"joint{i}" for i in range(1, 7)]
    np.testing.assert_allclose(np.degrees(ns12.lower_limits), [-180, -60, -170, -2700, -120, -2700], atol=1e-9)
    np.testing.assert_allclose(np.degrees(ns12.upper_limits), [180, 155, 110, 2700, 120, 2700], atol=1e-9)
    # package-data file and the copy compiled into the C++ library are the same text
    assert ns12.urdf_digest() == elmcal.RobotModel.preset("ns12-185").urdf_digest()


def test_appendix_a_reproduces(ns12):
    rows = thesis.appendix_a_check(ns12)
    assert len(rows) == 7
    for r in rows:
        assert r["fk_error_mm"] <= 0.02, r["point"]
        assert abs(r["fk_pos"][4] - 90.0) <= 0.005
        assert r["fk_rot_error_deg"] <= 0.005
        assert r["ik_status"] == elmcal.IkStatus.ok
        assert r["ik_max_joint_error_deg"] <= 0.005, r["point"]
        assert r["cnfg_fk"] == "W"


def test_vectorised_fk_equals_single_calls(ns12, rng):
    Q = random_q(ns12, 500, rng)
    T = ns12.fk(Q)
    assert T.shape == (500, 4, 4)
    for i in range(0, 500, 50):
        np.testing.assert_array_equal(T[i], ns12.fk(Q[i]))
    J = ns12.jacobian(Q[:10])
    assert J.shape == (10, 6, 6)
    np.testing.assert_array_equal(J[3], ns12.jacobian(Q[3]))


def test_jacobian_finite_differences(ns12, rng):
    q = random_q(ns12, 1, rng)[0]
    J = ns12.jacobian(q)
    h = 1e-7
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = h
        v = (ns12.fk(q + dq)[:3, 3] - ns12.fk(q)[:3, 3]) / h
        np.testing.assert_allclose(J[:3, i], v, atol=1e-5)


def test_vectorised_ik_round_trip(ns12, rng):
    ik = elmcal.AnalyticIK(ns12)
    Q = random_q(ns12, 3000, rng)
    Q = Q[Q[:, 4] < -0.01]  # the 'W' half of the wrist range
    T = ns12.fk(Q)
    # solve each with its own configuration flags
    for q, t in zip(Q[:200], T[:200]):
        qs, st = ik.solve(t, ik.config_of(q))
        assert st == elmcal.IkStatus.ok
        np.testing.assert_allclose(qs, q, atol=1e-8)
    # vectorised over one flag set: every solution reaches its target
    Qs, status = ik.solve(T, "W")
    ok = status == int(elmcal.IkStatus.ok)
    assert ok.mean() > 0.3
    np.testing.assert_allclose(ns12.fk(Qs[ok])[:, :3, 3], T[ok][:, :3, 3], atol=1e-9)


def test_all_eight_branches(ns12):
    ik = elmcal.AnalyticIK(ns12)
    q = np.radians([10, 30, -100, 20, -40, 15])
    sols = ik.solve_all(ns12.fk(q))
    assert len(sols) == 8
    valid = [s for s in sols if s.is_valid]
    assert len(valid) >= 4
    for k, s in enumerate(sols):
        if s.is_valid:
            assert ik.config_of(s.q).branch() == k
            np.testing.assert_allclose(ns12.fk(s.q), ns12.fk(q), atol=1e-9)
        elif s.status == elmcal.IkStatus.out_of_reach:
            assert np.isnan(s.q).all()


def test_numeric_ik_matches_analytic(ns12, rng):
    ik = elmcal.AnalyticIK(ns12)
    nik = elmcal.NumericIK(ns12, tol_position_m=1e-8, tol_orientation_rad=1e-8)
    for q in random_q(ns12, 20, rng):
        r = nik.solve(ns12.fk(q), q + 0.05)
        assert r.status == elmcal.IkStatus.ok
        assert r.position_error_m <= 1e-8
        qa, st = ik.solve(ns12.fk(q), ik.config_of(r.q))
        assert st == elmcal.IkStatus.ok
        np.testing.assert_allclose(qa, r.q, atol=1e-4)


def test_thesis_perturbation(ns12):
    real = ns12.perturbed(elmcal.GeometricPerturbation.thesis())
    d = (real.fk(np.zeros(6)) - ns12.fk(np.zeros(6)))[:3, 3] * 1000
    np.testing.assert_allclose(d, [0, 0, 5], atol=1e-9)
    q = np.radians([0, 0, -90, 0, 0, 0])
    d = (real.fk(q) - ns12.fk(q))[:3, 3] * 1000
    np.testing.assert_allclose(d, [3, 0, 2], atol=1e-9)
    custom = elmcal.GeometricPerturbation({"joint2": elmcal.JointPerturbation(zero_offset=0.001)})
    assert not np.allclose(ns12.perturbed(custom).fk(q), ns12.fk(q))


@pytest.mark.parametrize("q, needle", [
    (np.zeros(5), "expected shape (6,) or (N, 6), got (5,)"),
    (np.zeros((3, 7)), "got (3, 7)"),
    (np.zeros((2, 2, 6)), "got (2, 2, 6)"),
    (np.array([0, 0, np.nan, 0, 0, 0]), "non-finite value nan at index 2"),
    (np.array([[0, 0, 0, 0, 0, 0], [0, np.inf, 0, 0, 0, 0]]), "at row 1, column 1"),
])
def test_bad_joint_arrays_raise_named_errors(ns12, q, needle):
    with pytest.raises(elmcal.InputError, match=None) as e:
        ns12.fk(q)
    assert needle in str(e.value)
    with pytest.raises(elmcal.InputError):
        ns12.jacobian(q)


def _urdf(joints, links="<link name='a'/><link name='b'/>"):
    return f"<?xml version='1.0'?><robot name='t'>{links}{joints}</robot>"


@pytest.mark.parametrize("text, needle", [
    ("<robot name='x'><link name='a'></robot>", "malformed XML at line 1"),
    (_urdf("<joint name='j' type='revolute'><parent link='a'/><child link='b'/>"
           "<limit lower='-1' upper='1' effort='1' velocity='1'/></joint>"), "joint 'j' of type revolute has no <axis>"),
    (_urdf("<joint name='j' type='planar'><parent link='a'/><child link='b'/><axis xyz='0 0 1'/></joint>"),
     "unsupported type 'planar'"),
    ("<notrobot/>", "no <robot> element"),
])
def test_bad_urdf_strings(text, needle):
    with pytest.raises(elmcal.UrdfError) as e:
        elmcal.RobotModel.from_urdf_string(text)
    assert needle in str(e.value)


def test_bad_urdf_files_and_chains(tmp_path):
    with pytest.raises(elmcal.UrdfError, match="cannot open URDF file"):
        elmcal.RobotModel.from_urdf_file(str(tmp_path / "missing.urdf"))
    with pytest.raises(elmcal.UrdfError, match="no chain from base link 'link3' to tip link 'link1'"):
        elmcal.RobotModel.from_urdf_file(elmcal.preset_path("ns12-185"), "link3", "link1")
    with pytest.raises(elmcal.InputError, match="neither a preset"):
        elmcal.load_robot("nonsense")
    assert issubclass(elmcal.UrdfError, elmcal.Error)


def test_not_ortho_parallel_is_named():
    text = _urdf("<joint name='j' type='revolute'><parent link='a'/><child link='b'/><axis xyz='0 0 1'/>"
                 "<limit lower='-1' upper='1' effort='1' velocity='1'/></joint>")
    with pytest.raises(elmcal.KinematicsError, match="needs 6 joints"):
        elmcal.AnalyticIK(elmcal.RobotModel.from_urdf_string(text))


def test_comau_frames_and_cnfg():
    T = comau.pos_to_transform(1000, 0, 500, 0, 90, 0)
    np.testing.assert_allclose(T[:3, 2], [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(comau.transform_to_pos(T), [1000, 0, 500, 0, 90, 0], atol=1e-9)
    c = comau.parse_cnfg("S W T6:-2")
    assert (c.shoulder_back, c.elbow_down, c.wrist_flip, c.turn6) == (True, False, True, -2)
    assert str(c) == "S W T6:-2"
    with pytest.raises(elmcal.InputError, match="unknown character 'Q'"):
        comau.parse_cnfg("Q")
    with pytest.raises(elmcal.InputError, match="E1 = 'x' is not a number"):
        comau.parse_pos("1,2,3,x,5,6")
    with pytest.raises(elmcal.InputError, match="transform: the 3x3 block is not a rotation"):
        comau.Frames(uframe=np.diag([2.0, 1, 1, 1]))


def test_reachability_reasons(ns12):
    ik = elmcal.AnalyticIK(ns12)
    far = comau.pos_to_transform(3000, 0, 0, 0, 90, 0)
    v = elmcal.check_reachability(ik, far, "W")
    assert v.status == elmcal.IkStatus.out_of_reach and "out of reach" in v.reason
    q = np.radians([-29.154, 19.128, -119.231, 1.132, 150.0, -0.752])
    v = elmcal.check_reachability(ik, ns12.fk(q), ik.config_of(q))
    assert v.status == elmcal.IkStatus.joint_limit and "joint5" in v.reason


def test_type_stubs_name_every_binding():
    import ast
    from pathlib import Path

    import elmcal._core as core

    stub = Path(elmcal.__file__).with_name("_core.pyi")
    if not stub.exists():  # installed without package data: the source tree has it
        stub = Path(__file__).resolve().parents[2] / "python" / "elmcal" / "_core.pyi"
    tree = ast.parse(stub.read_text())
    names = next(n.value for n in tree.body if isinstance(n, ast.AnnAssign) and n.target.id == "__all__")
    in_stub = {e.value for e in names.elts}
    public = {k for k in dir(core) if not k.startswith("_")}
    assert public == in_stub, f"run `make stubs`: missing {public - in_stub}, stale {in_stub - public}"
