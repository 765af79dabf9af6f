"""Property tests (Hypothesis) of every Python reader of user files.

The rule (issue #11): any bytes at all either read into finite values or raise elmcal.Error (the
CLI turns it into exit 2 with the message); never another exception. Inputs are drawn three ways:
raw bytes, the kept corpus (tests/fuzz/corpus and tests/python/corpus) with random edits, and
well-formed files of random finite values, which must read back to what was written.

`make fuzz` runs them with the `fuzz` profile (more examples); the test suite with `ci`.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import elmcal
from elmcal.control import comau
from elmcal.data import ipa, measurements
from elmcal import io, twin
from elmcal.calibration import elm as elm_mod

settings.register_profile("ci", max_examples=150, deadline=None,
                          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
settings.register_profile("fuzz", max_examples=5000, deadline=None,
                          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
settings.load_profile(os.environ.get("ELMCAL_HYPOTHESIS_PROFILE", "ci"))

ROOT = Path(__file__).resolve().parents[2]
CORPUS = [p.read_bytes() for d in (ROOT / "tests" / "fuzz" / "corpus", ROOT / "tests" / "python" / "corpus", ROOT / "data" / "twins")
          if d.exists() for p in sorted(d.rglob("*")) if p.is_file() and p.stat().st_size < 300_000]
HOSTILE = [b"1e999", b"nan", b"-inf", b"0x4b0", b"1_000", b"\xff\xfe", b"\x00", b"\xe2\x80\xa8", b"\x0b",
           b";", b",", b"\n", b"\"", b"9" * 400, b"-0", b"1e-400"]


@st.composite
def mutated(draw):
    """A corpus file with a few random edits (the shape of the crashes the issue lists)."""
    s = bytearray(draw(st.sampled_from(CORPUS)))
    for _ in range(draw(st.integers(0, 6))):
        op = draw(st.sampled_from(["flip", "insert", "delete", "truncate", "hostile"]))
        at = draw(st.integers(0, len(s)))
        if op == "flip" and s:
            s[min(at, len(s) - 1)] ^= 1 << draw(st.integers(0, 7))
        elif op == "insert":
            s[at:at] = draw(st.binary(min_size=1, max_size=8))
        elif op == "delete":
            del s[at:at + draw(st.integers(1, 40))]
        elif op == "truncate":
            del s[at:]
        else:
            s[at:at] = draw(st.sampled_from(HOSTILE))
    return bytes(s)


ANY_BYTES = st.one_of(st.binary(max_size=400), mutated())


def _read(tmp_path, data: bytes, reader, suffix=".csv"):
    """Run reader on a file holding data; return its result, or None when it refused with elmcal.Error."""
    p = tmp_path / f"in{suffix}"
    p.write_bytes(data)
    try:
        return reader(p)
    except elmcal.Error as e:
        assert str(e), "an error without a message"
        return None


def _all_finite(d: dict):
    for k, v in d.items():
        if isinstance(v, np.ndarray) and v.dtype.kind == "f":
            assert np.isfinite(v).all(), f"non-finite value in '{k}'"


@given(ANY_BYTES)
@example(b"pose,j1_deg\n1,\xff\n")
@example("pose,j²_deg,x_mm,y_mm,z_mm,mx_mm,my_mm,mz_mm\n1,0,0,0,0,0,0,0\n".encode())
@example(b"pose,x_mm,y_mm,z_mm,mx_mm,my_mm,mz_mm\n")
@example("pose,x_mm,y_mm,z_mm,mx_mm,my_mm,mz_mm\u20281,1,2,3,1,2,3\n".encode())
def test_measurement_csv_any_bytes(tmp_path, data):
    r = _read(tmp_path, data, measurements.read)
    if r is not None:
        _all_finite(r)


@given(ANY_BYTES)
@example(b"Timestamp;Goal x\n")
@example(b"Timestamp;Goal x;Goal y;Goal z;Goal roll;Goal pitch;Goal yaw;shoulder_pan_joint;shoulder_lift_joint;"
         b"elbow_joint;wrist_1_joint;wrist_2_joint;wrist_3_joint;measurement_x;measurement_y;measurement_z\n"
         b"nan;1;1;1;1;1;1;1;1;1;1;1;1;1;1;1\n")
def test_ipa_file_any_bytes(tmp_path, data):
    r = _read(tmp_path, data, ipa.read)
    if r is not None:
        for c in ipa.REQUIRED:
            assert np.isfinite(r[c]).all(), c


@given(ANY_BYTES)
@example(b"1 2 3\n1.9 2\n")
@example(b"\xff 1 2\n")
def test_elm_text_any_bytes(tmp_path, data):
    r = _read(tmp_path, data, io.read_elm_text, ".txt")
    if r is not None:
        T, X = r
        assert np.isfinite(T).all() and np.isfinite(X).all()


@given(ANY_BYTES)
def test_model_and_calibration_files_any_bytes(tmp_path, data):
    _read(tmp_path, data, elm_mod.load, ".json")
    _read(tmp_path, data, lambda p: elmcal.Calibration.load(str(p)), ".json")


@given(ANY_BYTES)
def test_twin_preset_any_bytes(tmp_path, data):
    _read(tmp_path, data, lambda p: twin.load_config(str(p)), ".toml")


@given(st.text(max_size=80))
@example("POS(1e999, 0, 0, 0, 0, 0, '')")
@example("POS(0x4b0,0,0,0,0,0,'')")
def test_pos_text_any_text(text):
    try:
        v = comau.parse_pos(text)
    except elmcal.Error:
        return
    assert all(math.isfinite(x) for x in v)


finite = st.floats(min_value=-1e5, max_value=1e5, allow_nan=False, allow_infinity=False)
positive_std = st.floats(min_value=1e-9, max_value=1e3, allow_nan=False, allow_infinity=False)


@given(st.integers(1, 20).flatmap(lambda n: st.tuples(
    st.integers(0, 4), st.sampled_from(["XYZ", "xyz", "ZYZ"]),
    st.lists(st.lists(finite, min_size=3 * 5 + 3, max_size=3 * 5 + 3), min_size=n, max_size=n),
    st.lists(positive_std, min_size=n, max_size=n), st.lists(st.floats(1e-9, 10.0), min_size=n, max_size=n))))
def test_body_columns_round_trip(tmp_path, cols):
    """More points of a body, an orientation with its convention and stated standard deviations: what
    measurements.write writes, measurements.read reads back (to the 1e-6 it prints)."""
    k, conv, body, s_mm, s_deg = cols
    body = np.array(body, float)
    body[:, :3] += 1000.0  # millimetres (all-small columns are refused as "looks like metres")
    m, others, ori = body[:, :3], body[:, 3:3 + 3 * k].reshape(len(body), k, 3), body[:, 15:18]
    p = tmp_path / "m.csv"
    measurements.write(p, joints=np.zeros((len(body), 2)), measured_mm=m, other_points_mm=others if k else None,
                       measured_orientation_deg=ori, orientation_convention=conv, std_mm=s_mm, std_deg=s_deg)
    r = measurements.read(p)
    np.testing.assert_allclose(r["measured_mm"], m, atol=1e-6)
    if k:
        np.testing.assert_allclose(r["other_points_mm"], others, atol=1e-6)
    else:
        assert "other_points_mm" not in r
    np.testing.assert_allclose(r["measured_orientation_deg"], ori, atol=1e-6)
    assert r["orientation_convention"] == conv
    np.testing.assert_allclose(r["std_mm"], s_mm, rtol=1e-5)  # 6 significant digits, however small
    np.testing.assert_allclose(r["std_deg"], s_deg, rtol=1e-5)


@given(st.integers(1, 30).flatmap(lambda n: st.tuples(
    st.lists(st.lists(finite, min_size=6, max_size=6), min_size=n, max_size=n),
    st.lists(st.lists(finite, min_size=3, max_size=3), min_size=n, max_size=n),
    st.lists(st.lists(finite, min_size=3, max_size=3), min_size=n, max_size=n))))
def test_measurement_csv_round_trip(tmp_path, cols):
    """What measurements.write writes, measurements.read reads back (to the 1e-6 it prints)."""
    q, x, m = (np.array(c, float) for c in cols)
    x[0], m[0] = 1000.0, 1000.0  # millimetres (all-small columns are refused as "looks like metres")
    p = tmp_path / "m.csv"
    measurements.write(p, joints=np.radians(q), xyz_mm=x, measured_mm=m, comments=["hypothesis"])
    r = measurements.read(p)
    np.testing.assert_allclose(np.degrees(r["joints"]), q, atol=1e-6)
    np.testing.assert_allclose(r["xyz_mm"], x, atol=1e-6)
    np.testing.assert_allclose(r["measured_mm"], m, atol=1e-6)
