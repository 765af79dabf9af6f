"""The measurement plausibility rules (elmcal.data.plausibility), as properties over generated data:
what each refuses, what it lets through, and what the message says the data probably are."""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import elmcal
from elmcal import InputError
from elmcal.data import plausibility
from elmcal.io import parse_number

UR10 = elmcal.load_robot("ur10")
SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def joints(seed, n, robot=UR10, span=0.6):
    """n configurations [deg] around the middle of the limits (within +-span of each range)."""
    rng = np.random.default_rng(seed)
    lo, hi = np.degrees(robot.lower_limits), np.degrees(robot.upper_limits)
    mid, half = (lo + hi) / 2, np.minimum((hi - lo) / 2, 170.0)
    return mid + span * half * rng.uniform(-1, 1, (n, robot.dof))


def measured(Q_deg, scale=1.0, noise_mm=0.02, seed=0):
    """The nominal UR10's flange points [mm] seen by a tracker 3 m away (rotated), times `scale`."""
    rng = np.random.default_rng(seed)
    P = UR10.fk_chain(np.radians(Q_deg))[:, :3, 3] * 1000.0
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return (P @ R.T + [3000.0, -500.0, 200.0]) * scale + rng.normal(0, noise_mm, P.shape)


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(12, 80), amp=st.floats(0.2, 3.1))
def test_radians_in_degree_columns_are_refused(seed, n, amp):
    Q = np.random.default_rng(seed).uniform(-amp, amp, (n, 6))  # radians in the _deg columns, read as degrees
    with pytest.raises(InputError, match="look like radians"):
        plausibility.check_joints(UR10, np.radians(Q), "f.csv")
    plausibility.check_joints(UR10, np.radians(Q), "f.csv", force=True)  # --force takes them


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(12, 80))
def test_degrees_within_the_limits_pass(seed, n):
    Q = joints(seed, n)
    Q[0, 0] = 10.0  # at least one value beyond +-pi: degrees
    plausibility.check_joints(UR10, np.radians(Q), "f.csv")


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), joint=st.integers(0, 5), pose=st.integers(0, 19),
       beyond=st.floats(1.5, 1e5))
def test_a_joint_beyond_its_limit_is_named_by_pose_and_joint(seed, joint, pose, beyond):
    Q = joints(seed, 20)
    Q[pose, joint] = np.degrees(UR10.upper_limits[joint]) + beyond
    with pytest.raises(InputError) as e:
        plausibility.check_joints(UR10, np.radians(Q), "f.csv")
    assert f"pose {pose + 1}: j{joint + 1}_deg" in str(e.value) and "limits" in str(e.value)


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), scale=st.sampled_from([1000.0, 25.4, 1e-3, 1e6]))
def test_points_at_the_wrong_scale_are_refused_with_the_scale(seed, scale):
    Q = joints(seed, 40)
    with pytest.raises(InputError) as e:
        plausibility.screen_registration(UR10, np.radians(Q), measured(Q, scale, seed=seed), (0, 0, 0), "f.csv")
    msg = str(e.value)
    if "look like metres" in msg:  # points within a few mm of each other: caught before the registration
        assert scale < 0.01
        return
    assert "misses by" in msg and "times as far" in msg and "--force" in msg, msg
    if scale in (1000.0, 1e6, 1e-3):
        assert "metres read as mm" in msg


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), noise=st.floats(0.0, 0.2))
def test_a_registered_robot_passes_and_keeps_every_pose(seed, noise):
    Q = joints(seed, 40)
    keep, notes = plausibility.screen_registration(UR10, np.radians(Q), measured(Q, 1.0, noise, seed), (0, 0, 0),
                                                   "f.csv")
    assert keep.all() and notes == []


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(40, 200), k=st.integers(1, 2), off=st.floats(30.0, 5e4))
def test_gross_outliers_are_named_and_dropped(seed, n, k, off):
    Q = joints(seed, n)
    P = measured(Q, seed=seed)
    rows = np.random.default_rng(seed).choice(n, k, replace=False)
    P[rows, 2] += off
    keep, notes = plausibility.screen_registration(UR10, np.radians(Q), P, (0, 0, 0), "f.csv")
    assert set(np.flatnonzero(~keep)) == set(rows)
    assert notes and all(f"{r + 1}" in notes[0] for r in rows) and "gross outlier" in notes[0]


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), distinct=st.integers(1, 11), copies=st.integers(2, 30))
def test_sets_of_too_few_distinct_poses_are_refused(seed, distinct, copies):
    Q = np.repeat(joints(seed, distinct), copies, axis=0)
    with pytest.raises(InputError, match=f"only {distinct} distinct pose"):
        plausibility.check_distinct(Q, "f.csv")


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet="0123456789.+-eE_xXabinf ,", min_size=0, max_size=12))
def test_numbers_are_plain_decimals_or_named(token):
    import re

    plain = re.fullmatch(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?", token)
    try:
        v = parse_number(token, "f: ")
    except InputError as e:
        assert str(e).startswith("f: '") and ("is not a number" in str(e) or "is not finite" in str(e))
        assert not plain or not np.isfinite(float(token))
        return
    assert plain and v == float(token) and np.isfinite(v)


@settings(max_examples=100, deadline=None)
@given(st.floats(allow_nan=False, allow_infinity=False))
def test_every_finite_float_as_python_writes_it_is_read_back(x):
    assert parse_number(repr(x), "f: ") == x
