"""The twin TOML checked like the URDF: unknown keys refused in every section, types and shapes
named, physical ranges enforced, messages naming the file and the field; and a structure-aware
fuzz (Hypothesis) of what a valid TOML can mean: every file loads into a twin that measures
finite points, or is refused with an InputError."""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import elmcal
from elmcal import InputError
from elmcal.twin import SCHEMA, Twin, load_config

UR10 = elmcal.load_robot("ur10")


def twin_of(tmp_path, text):
    p = tmp_path / "twin.toml"
    p.write_text(text)
    return Twin(UR10, load_config(str(p)), seed=1), str(p)


def refused(tmp_path, text):
    with pytest.raises(InputError) as e:
        twin_of(tmp_path, text)
    msg = str(e.value)
    assert "twin.toml" in msg, msg  # the file is named
    return msg


@pytest.mark.parametrize("text, field", [
    ("[compliance]\nstiffness_Nm_per_rad = [1e5, 1e5, 1e5, 1e5, 1e5, 1e5]\nlink_mass_kg = { upper_arm_link = 'heavy' }\n",
     "link_mass_kg.upper_arm_link"),                                                  # a string for a mass
    ("[repeatability]\nrp_mm = [0.02]\n", "rp_mm"),                                   # a list for a scalar
    ("compliance = 3\n", "[compliance]"),                                             # a scalar for a table
    ("[geometry.elbow_joint]\norigin_rpy_deg = [0.1, 0.2]\n", "origin_rpy_deg"),      # a 2-vector for rpy
    ("[measurement]\ntracker_position_mm = 'far'\n", "tracker_position_mm"),
    ("[geometry]\nelbow_joint = 5\n", "[geometry.elbow_joint]"),
    ("[transmission.elbow_joint]\nharmonics = [1.5]\nsin_urad = [1]\ncos_urad = [1]\n", "harmonics"),
    ("[transmission.elbow_joint]\nharmonics = [1, 2]\nsin_urad = [1]\ncos_urad = [1, 2]\n", "sin_urad"),
])
def test_types_and_shapes_are_named(tmp_path, text, field):
    msg = refused(tmp_path, text)
    assert field in msg, msg
    assert "incompatible function arguments" not in msg


@pytest.mark.parametrize("section, key", [
    ("repeatability", "rp_mn"), ("measurement", "noise_uM"), ("compliance", "stifness_Nm_per_rad"),
    ("thermal", "delta_T"), ("backlash", "play"), ("geometry.elbow_joint", "zero_offset"),
    ("transmission.elbow_joint", "harmonic"),
])
def test_a_misspelt_key_is_refused_in_every_section(tmp_path, section, key):
    msg = refused(tmp_path, f"[{section}]\n{key} = 1\n")
    assert "unknown key" in msg and key in msg, msg


@pytest.mark.parametrize("text, field", [
    ("[measurement]\nnoise_um = inf\n", "noise_um"),
    ("[measurement]\nnoise_um = nan\n", "noise_um"),
    ("[measurement]\nnoise_um = -1\n", "noise_um"),
    ("[compliance]\nstiffness_Nm_per_rad = [1e5, -1e5, 1e5, 1e5, 1e5, 1e5]\n", "stiffness_Nm_per_rad"),
    ("[compliance]\nstiffness_Nm_per_rad = [1e5, 0, 1e5, 1e5, 1e5, 1e5]\n", "stiffness_Nm_per_rad"),  # was "q: non-finite value inf at index 1"
    ("[compliance]\nstiffness_Nm_per_rad = [1e5, 1e5, 1e5, 1e5, 1e5, 1e5]\npayload_kg = -2\n", "payload_kg"),
    ("[compliance]\nstiffness_Nm_per_rad = [1e5, 1e5, 1e5, 1e5, 1e5, 1e5]\nlink_mass_kg = { forearm_link = -3 }\n",
     "link_mass_kg.forearm_link"),
    ("[backlash]\nplay_deg = [0.01, -0.01, 0, 0, 0, 0]\n", "play_deg"),
    ("[thermal]\nalpha_per_K = -1e-5\n", "alpha_per_K"),
    ("[thermal]\ndelta_T_K = 5000\n", "delta_T_K"),
    ("[repeatability]\nrp_mm = 1e300\n", "rp_mm"),
    ("[geometry.elbow_joint]\nzero_offset_deg = 1e300\n", "zero_offset_deg"),
])
def test_values_outside_their_physical_range_are_refused(tmp_path, text, field):
    msg = refused(tmp_path, text)
    assert field in msg, msg


def test_a_valid_twin_still_loads_and_measures(tmp_path):
    twin, _ = twin_of(tmp_path, "[geometry.elbow_joint]\norigin_xyz_mm = [0.4, 0, -0.2]\n"
                                "[measurement]\nnoise_um = 10\nnoise_um_per_m = 5\n"
                                "[thermal]\ndelta_T_K = 2\nalpha_per_K = 1.2e-5\n")
    P = twin.measure(np.zeros((3, 6)))
    assert P.shape == (3, 3) and np.all(np.isfinite(P))


# --- structure-aware fuzz: valid TOML, any meaning ------------------------------------------------

def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f'"{k}" = {_toml_value(x)}' for k, x in v.items()) + " }"
    raise TypeError(v)


numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6),
                    st.sampled_from([0, 1e-3, 1e5, 1e12, -1.0, 1e300]))
values = st.recursive(st.one_of(numbers, st.booleans(), st.text(max_size=5)),
                      lambda inner: st.one_of(st.lists(inner, max_size=8),
                                              st.dictionaries(st.sampled_from(["upper_arm_link", "forearm_link", "x"]),
                                                              inner, max_size=3)), max_leaves=12)
key_names = {sec: list(keys) + ["typo"] for sec, keys in SCHEMA.items()}


@st.composite
def twin_texts(draw):
    lines = []
    for sec in draw(st.lists(st.sampled_from(sorted(SCHEMA)), unique=True, max_size=4)):
        header = f"{sec}.{draw(st.sampled_from(['elbow_joint', 'wrist_1_joint', 'no_such_joint']))}" \
            if sec in ("geometry", "transmission") else sec
        lines.append(f"[{header}]")
        for k in draw(st.lists(st.sampled_from(key_names[sec]), unique=True, max_size=5)):
            v = draw(st.one_of(values, st.lists(numbers, min_size=6, max_size=6), st.lists(numbers, min_size=3, max_size=3)))
            lines.append(f"{k} = {_toml_value(v)}")
    return "\n".join(lines) + "\n"


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=twin_texts())
def test_any_meaning_loads_into_a_finite_twin_or_is_refused_by_name(tmp_path, text):
    try:
        twin, _ = twin_of(tmp_path, text)
    except InputError as e:
        assert "twin.toml" in str(e)
        return
    P = twin.measure(np.radians([[0, -90, 90, -90, -90, 0], [30, -60, 60, -80, -90, 10]]))
    assert np.all(np.isfinite(P)), text
    assert np.all(np.abs(P) < 100), text  # metres: a twin never moves the point kilometres
