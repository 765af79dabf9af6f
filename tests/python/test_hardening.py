"""Regression tests of the inputs issue #11 found giving tracebacks or silent wrong answers:
each is a named error with exit code 2 now, and nothing is written."""
import subprocess
import sys

import pytest

import elmcal
from elmcal import io, ipa
from elmcal import measurements as M


def run(*a):
    return subprocess.run([sys.executable, "-m", "elmcal", *map(str, a)], capture_output=True, text=True)


GOOD = "pose,j1_deg,j2_deg,j3_deg,j4_deg,j5_deg,j6_deg,x_mm,y_mm,z_mm,mx_mm,my_mm,mz_mm\n" + "".join(
    f"{i},{i},0,0,0,-45,0,{1000 + i},0,800,{1000.1 + i},0,800\n" for i in range(20))


def test_non_utf8_bytes_are_named(tmp_path):
    for name, reader in (("m.csv", M.read), ("e.txt", io.read_elm_text), ("i.csv", ipa.read)):
        f = tmp_path / name
        f.write_bytes(GOOD.encode()[:80] + b"\xff\xfe" + GOOD.encode()[80:])
        with pytest.raises(elmcal.InputError, match=r"line 2: byte 0xff at offset 80 is not UTF-8"):
            reader(f)
    p = run("evaluate", tmp_path / "nope.json", tmp_path / "m.csv")
    assert p.returncode == 2 and "Traceback" not in p.stderr


def test_non_utf8_in_a_cpp_message_reaches_python(tmp_path):
    # the message quotes the joint's name, whose bytes are not UTF-8 (was: UnicodeDecodeError in pybind11)
    f = tmp_path / "r.urdf"
    f.write_bytes(b"<robot name='r'><link name='a'/><link name='b'/><joint name='j\xff' type='revolute'>"
                  b"<parent link='a'/><child link='b'/><limit lower='-1' upper='1' effort='1' velocity='1'/>"
                  b"</joint></robot>")
    with pytest.raises(elmcal.UrdfError, match=r"joint 'j\\xff'"):
        elmcal.RobotModel.from_urdf_file(str(f))


def test_a_superscript_in_a_joint_header_is_an_unknown_column(tmp_path):
    f = tmp_path / "m.csv"
    f.write_text(GOOD.replace("j2_deg", "j\u00b2_deg", 1))
    with pytest.raises(elmcal.InputError, match="unknown column"):
        M.read(f)


def test_line_separators_inside_a_line_do_not_split_it(tmp_path):
    # splitlines() broke lines at VT and U+2028: only \n (and \r) end a line now
    f = tmp_path / "m.csv"
    f.write_text(GOOD.replace(",0,800\n", ",0\u2028,800\n").replace(",-45,", ",-45\x0b,"))
    d = M.read(f)
    assert len(d["pose"]) == 20 and d["measured_mm"][3, 2] == 800


def test_ipa_header_only_and_non_finite_measurements_are_refused(tmp_path):
    head = ("Timestamp;Goal x;Goal y;Goal z;Goal roll;Goal pitch;Goal yaw;" + ";".join(ipa.JOINTS)
            + ";measurement_x;measurement_y;measurement_z")
    f, out = tmp_path / "h.csv", tmp_path / "out.csv"
    out.write_text("keep me\n")
    f.write_text(head + "\n")
    p = run("convert", "--from", "ipa", f, "-o", out)
    assert p.returncode == 2 and "no data lines" in p.stderr and out.read_text() == "keep me\n"
    f.write_text(head + "\n" + ";".join(["1"] * 13) + ";nan;2;3\n")
    p = run("convert", "--from", "ipa", f, "-o", out)
    assert p.returncode == 2 and "'measurement_x': 'nan' is not finite" in p.stderr
    assert out.read_text() == "keep me\n"


def test_huge_cnfg_turn_is_an_error_not_a_traceback():
    p = run("pos-to-jnt", "--cnfg", "T4:99999999999", "1354", "-18", "764", "0", "90", "0")
    assert p.returncode == 2 and "out of range" in p.stderr and "Traceback" not in p.stderr


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    d = tmp_path_factory.mktemp("sim")
    assert run("simulate", "--twin", "thesis", "--poses", "60", "-o", d / "id.csv").returncode == 0
    assert run("fit", d / "id.csv", "-o", d / "m.json", "--robot", "ns12-185").returncode == 0
    return d


def test_an_output_that_is_an_input_is_refused(sim):
    before = (sim / "id.csv").read_bytes()
    p = run("fit", sim / "id.csv", "-o", sim / "id.csv")
    assert p.returncode == 2 and "is the input" in p.stderr and (sim / "id.csv").read_bytes() == before
    p = run("compensate", sim / "m.json", sim / "id.csv", "-o", sim / "id.csv")
    assert p.returncode == 2 and "is the input" in p.stderr and (sim / "id.csv").read_bytes() == before


def test_an_output_folder_that_does_not_exist_is_named_before_any_work(sim, tmp_path):
    # was: a traceback after the calibration file had been written
    p = run("calibrate", sim / "id.csv", "--robot", "ns12-185", "-o", tmp_path / "c.json",
            "--urdf", tmp_path / "nope" / "x.urdf")
    assert p.returncode == 2 and "folder" in p.stderr and "does not exist" in p.stderr
    assert not (tmp_path / "c.json").exists() and "Traceback" not in p.stderr


def test_integer_options_are_range_checked(sim, tmp_path):
    p = run("fit", sim / "id.csv", "-o", tmp_path / "m.json", "--hidden", "2147483648")
    assert p.returncode == 2 and "--hidden: 2147483648 is out of range" in p.stderr
    assert not (tmp_path / "m.json").exists()


def test_json_never_prints_infinity(sim, tmp_path):
    lines = (sim / "id.csv").read_text().splitlines()
    head = lines[[i for i, ln in enumerate(lines) if ln.startswith("pose,")][0]].split(",")
    rows = [ln.split(",") for ln in lines if ln and ln[0].isdigit()]
    rows[0][head.index("mx_mm")] = "1e308"
    rows[1][head.index("mx_mm")] = "-1e308"
    (tmp_path / "v.csv").write_text(",".join(head) + "\n" + "\n".join(",".join(r) for r in rows) + "\n")
    p = run("evaluate", sim / "m.json", tmp_path / "v.csv", "--json")
    assert "Infinity" not in p.stdout and "NaN" not in p.stdout
    assert p.returncode == 2 and "non-finite" in p.stderr


def test_classification_labels_must_be_whole_numbers(tmp_path):
    f = tmp_path / "c.txt"
    f.write_text("".join(f"{lab} {i} {i * i}\n" for i, lab in enumerate([1, 2, 1.9, 1, 2, 1.2] * 4)))
    p = run("elm", "train", f, "--type", "classification", "-o", tmp_path / "m.json")
    assert p.returncode == 2 and "sample 3: label 1.9 is not a whole number" in p.stderr
    assert not (tmp_path / "m.json").exists()
    f.write_text("".join(f"{lab} {i} {i * i}\n" for i, lab in enumerate([1, 1e300] * 6)))
    p = run("elm", "train", f, "--type", "classification", "-o", tmp_path / "m.json")
    assert p.returncode == 2 and "label 1e+300 is not a whole number within" in p.stderr


def test_an_axis_whose_norm_overflows_is_normalised(tmp_path):
    # was: it passed the zero-axis check and failed later as "not a rotation matrix"
    ur = (elmcal.RobotModel.preset("ur10").urdf)
    text = ur.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 1e200 1e200"/>', 1)
    assert text != ur
    r = elmcal.RobotModel.from_urdf_string(text)
    assert abs(float(sum(v * v for v in r.joint(0).axis)) - 1.0) < 1e-12


def test_auto_hidden_with_huge_targets_names_the_problem():
    import numpy as np

    X = np.random.default_rng(0).normal(size=(40, 3))
    with pytest.raises(elmcal.InputError, match="non-finite leave-one-out error"):
        elmcal.ELMRegressor(n_hidden="auto").fit(X, np.full(40, 1e200) * (1 + X[:, 0]))


def test_a_write_size_limit_is_a_named_error_and_keeps_the_old_file(tmp_path):
    # was: an OSError traceback in simulate
    import resource

    out = tmp_path / "id.csv"
    out.write_text("keep me\n")

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (2000, 2000))

    p = subprocess.run([sys.executable, "-m", "elmcal", "simulate", "--twin", "thesis", "--poses", "200",
                        "-o", str(out)], capture_output=True, text=True, preexec_fn=limit)
    assert p.returncode == 2 and f"cannot write '{out}'" in p.stderr and "Traceback" not in p.stderr
    assert out.read_text() == "keep me\n"
    assert [f.name for f in tmp_path.iterdir()] == ["id.csv"]  # no temporary file left


def test_sigterm_during_a_write_leaves_no_temporary_file(tmp_path):
    """The CLI turns SIGTERM into SystemExit, so an atomic write in progress removes its temporary
    file (was: a hidden partial .NAME.*.tmp after a kill); the old file is kept."""
    import subprocess
    import sys

    out = tmp_path / "out.csv"
    out.write_text("old\n")
    code = ("import os, signal\nfrom elmcal import cli, io\nsignal.signal(signal.SIGTERM, cli._terminate)\n"
            f"with io.atomic_path({str(out)!r}) as tmp:\n    open(tmp, 'w').write('partial')\n"
            "    os.kill(os.getpid(), signal.SIGTERM)\n    import time; time.sleep(5)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30)
    assert p.returncode == 128 + 15, p.stderr
    assert sorted(x.name for x in tmp_path.iterdir()) == ["out.csv"] and out.read_text() == "old\n"
