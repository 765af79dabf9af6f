"""Measurements in another layout: `elmcal convert --from csv --columns SPEC`, then the whole path
(convert -> calibrate -> evaluate) on a table as a user of another tool has it."""
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from elmcal import InputError
from elmcal.data import csv_import
from elmcal.data import measurements as M


def run(*a):
    return subprocess.run([sys.executable, "-m", "elmcal", *map(str, a)], capture_output=True, text=True)


@pytest.fixture(scope="module")
def twin(tmp_path_factory):
    d = tmp_path_factory.mktemp("layout")
    for name, n, seed in (("id.csv", 300, 1), ("later.csv", 100, 2)):
        assert run("simulate", "--robot", "ur10", "--poses", n, "--seed", seed, "-o", d / name, "--quiet").returncode == 0
    return d


def write_layout(data, path, sep=";", decimal_comma=True, joints_rad=True, nominal_m=True):
    """A table as another tool writes it: an id, joints q1.., the nominal point and its deviation."""
    Q = data["joints"] if joints_rad else np.degrees(data["joints"])
    X = data["xyz_mm"] / (1000.0 if nominal_m else 1.0)
    D = data["measured_mm"] - data["xyz_mm"]
    head = ["id"] + [f"q{i + 1}" for i in range(Q.shape[1])] + ["x_t", "y_t", "z_t", "x_dif", "y_dif", "z_dif"]
    lines = [sep.join(head)]
    for i in range(len(Q)):
        vals = [f"{v:.10g}" for v in (*Q[i], *X[i], *D[i])]
        if decimal_comma:
            vals = [v.replace(".", ",") for v in vals]
        lines.append(sep.join([str(i + 1)] + vals))
    path.write_text("\r\n".join(lines) + "\r\n")


def spec(joints_rad=True, nominal_m=True):
    ju, nu = (":rad" if joints_rad else ""), (":m" if nominal_m else "")
    return (",".join(f"j{i}_deg=q{i}{ju}" for i in range(1, 7)) + "," + ",".join(f"{a}_mm={a}_t{nu}" for a in "xyz")
            + "," + ",".join(f"m{a}_mm={a}_t{nu}+{a}_dif" for a in "xyz") + ",pose=id")


def test_convert_calibrate_evaluate_on_a_table_of_another_layout(twin, tmp_path):
    for name in ("id.csv", "later.csv"):
        write_layout(M.read(twin / name), tmp_path / f"other_{name}")
        p = run("convert", "--from", "csv", tmp_path / f"other_{name}", "-o", tmp_path / f"conv_{name}", "--columns",
                spec())
        assert p.returncode == 0 and "user frame" in p.stdout, p.stderr
    got, want = M.read(tmp_path / "conv_id.csv"), M.read(twin / "id.csv")
    np.testing.assert_allclose(np.degrees(got["joints"]), np.degrees(want["joints"]), atol=1e-6)
    np.testing.assert_allclose(got["measured_mm"], want["measured_mm"], atol=1e-5)
    assert got["pose"][:3] == ["1", "2", "3"]
    p = run("calibrate", tmp_path / "conv_id.csv", "--robot", "ur10", "-o", tmp_path / "cal.json", "--json")
    assert p.returncode == 0, p.stderr
    e = run("evaluate", tmp_path / "cal.json", tmp_path / "conv_later.csv", "--json")
    assert e.returncode == 0, e.stderr
    import json

    r = json.loads(e.stdout)
    assert r["after"]["rms_mm"] < 0.5 * r["before"]["rms_mm"], r


@settings(max_examples=20, deadline=None)
@given(sep=st.sampled_from([";", "\t", ","]), comma=st.booleans(), rad=st.booleans(), metres=st.booleans())
def test_every_layout_reads_back_the_same_numbers(tmp_path_factory, sep, comma, rad, metres):
    if sep == "," and comma:
        comma = False  # decimal commas need another separator
    d = tmp_path_factory.mktemp("h")
    rng = np.random.default_rng(3)
    data = {"joints": np.radians(rng.uniform(-170, 170, (15, 6))), "xyz_mm": rng.uniform(-900, 900, (15, 3))}
    data["measured_mm"] = data["xyz_mm"] + rng.normal(0, 0.3, (15, 3))
    write_layout(data, d / "t.txt", sep, comma, rad, metres)
    n, frame = csv_import.convert(d / "t.txt", d / "o.csv", spec(rad, metres))
    got = M.read(d / "o.csv")
    assert n == 15 and frame == "user"
    np.testing.assert_allclose(np.degrees(got["joints"]), np.degrees(data["joints"]), atol=1e-6)
    np.testing.assert_allclose(got["measured_mm"], data["measured_mm"], atol=1e-6)


@pytest.mark.parametrize("bad, needle", [
    ("j1_deg", "is not COLUMN=SOURCE"), ("q_deg=q1", "is not an elmcal column"), ("j1_deg=q1:furlong", "unknown unit"),
    ("j1_deg=q1:m", "is not a unit of an angle"), ("j1_deg=q1,j1_deg=q2", "given twice"), ("j1_deg=", "without a source"),
    ("j1_deg=nosuch,mx_mm=x_t,my_mm=y_t,mz_mm=z_t", "no column 'nosuch'"), ("j1_deg=#99,mx_mm=#2,my_mm=#3,mz_mm=#4", "#99"),
    ("j2_deg=q2,mx_mm=x_t,my_mm=y_t,mz_mm=z_t", "without gaps"), ("j1_deg=q1,mx_mm=x_t,my_mm=y_t", "come together"),
    ("j1_deg=q1", "mx_mm, my_mm, mz_mm is needed")])
def test_a_bad_column_map_is_named(tmp_path, bad, needle):
    rng = np.random.default_rng(1)
    write_layout({"joints": np.radians(rng.uniform(-90, 90, (5, 6))), "xyz_mm": rng.uniform(0, 900, (5, 3)),
                  "measured_mm": rng.uniform(0, 900, (5, 3))}, tmp_path / "t.csv")
    with pytest.raises(InputError, match=needle):
        csv_import.convert(tmp_path / "t.csv", tmp_path / "o.csv", bad)
    assert not (tmp_path / "o.csv").exists()


def test_a_bad_number_in_the_table_is_named_by_line_and_column(tmp_path):
    (tmp_path / "t.csv").write_text("a;b;c;d\n1,5;2;3;4\n1;2;1_000;4\n")
    with pytest.raises(InputError, match=r"line 3, column 'c': '1_000' is not a number"):
        csv_import.convert(tmp_path / "t.csv", tmp_path / "o.csv", "x_mm=a,y_mm=b,z_mm=c,mx_mm=a,my_mm=b,mz_mm=d")
