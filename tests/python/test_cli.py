import json
import subprocess
import sys

import numpy as np
import pytest

from elmcal.twin import thesis


def run(*args):
    return subprocess.run([sys.executable, "-m", "elmcal", *args], capture_output=True, text=True)


@pytest.mark.parametrize("row", thesis.appendix_a(), ids=lambda r: f"point{r['point']}")
def test_pos_to_jnt_json_reproduces_appendix(row):
    p = run("pos-to-jnt", "--robot", "ns12-185", "--uframe", "0,0,0,0,0,30", "--cnfg", row["cnfg"],
            "--json", *[f"{v:g}" for v in row["pos"]])
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert list(out) == ["joints_deg"]
    np.testing.assert_allclose(out["joints_deg"], row["joints_deg"], atol=0.005)


def test_jnt_to_pos_json():
    row = thesis.appendix_a()[0]
    p = run("jnt-to-pos", "--uframe", "0,0,0,0,0,30", "--json", *[f"{v:g}" for v in row["joints_deg"]])
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["cnfg"] == "W"
    np.testing.assert_allclose(out["pos"][:3], row["pos"][:3], atol=0.02)
    np.testing.assert_allclose(out["pos"][4], 90, atol=0.005)


def test_text_output_and_tool():
    p = run("jnt-to-pos", "--tool", "0,0,100,0,0,0", "0", "0", "0", "0", "0", "0")
    assert p.returncode == 0
    # candle, TCP 100 mm beyond the flange
    assert p.stdout.startswith("POS(115.000, 0.000, 2365.000")


def test_unreachable_and_bad_input_exit_with_named_errors():
    p = run("pos-to-jnt", "4000", "0", "0", "0", "90", "0")
    assert p.returncode == 3 and "out of reach" in p.stderr and p.stdout == ""
    p = run("pos-to-jnt", "--cnfg", "WX", "1000", "0", "1000", "0", "90", "0")
    assert p.returncode == 2 and "unknown character 'X'" in p.stderr
    p = run("pos-to-jnt", "--uframe", "0,0,0", "1000", "0", "1000", "0", "90", "0")
    assert p.returncode == 2 and "--uframe: expected 6 comma-separated values" in p.stderr
    p = run("jnt-to-pos", "1", "2", "3")
    assert p.returncode == 2 and "expected 6 joint values, got 3" in p.stderr
    p = run("jnt-to-pos", "--robot", "/nonexistent.urdf", "0", "0", "0", "0", "0", "0")
    assert p.returncode == 2 and "cannot open URDF file '/nonexistent.urdf'" in p.stderr


def test_info_and_demo_name_the_elm_simd_level():
    import os

    from elmcal import _core

    p = run("info", "--robot", "ns12-185", "--json")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["elm_simd_level"] == _core.simd_level()
    d = subprocess.run([sys.executable, "-m", "elmcal", "demo"], capture_output=True, text=True,
                       env=dict(os.environ, ELMCAL_SIMD="baseline"))
    assert d.returncode == 0, d.stderr
    assert "== ELM kernels: baseline" in d.stdout and "worst: FK" in d.stdout
