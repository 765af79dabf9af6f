"""Inputs that once gave tracebacks or silent wrong answers (fuzzing and review): each is a named
error with exit code 2 now, and nothing is written. One test per class of bad input."""
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import elmcal
from elmcal import io
from elmcal.data import ipa
from elmcal.data import measurements as M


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


def test_a_name_that_is_not_utf8_is_named_by_byte_and_line(tmp_path):
    # was: UnicodeDecodeError in pybind11 on the joint's name; now the URDF is refused first
    f = tmp_path / "r.urdf"
    f.write_bytes(b"<robot name='r'>\n<link name='a'/><link name='b'/><joint name='j\xff' type='revolute'>"
                  b"<parent link='a'/><child link='b'/><limit lower='-1' upper='1' effort='1' velocity='1'/>"
                  b"</joint></robot>")
    with pytest.raises(elmcal.UrdfError, match=r"byte 0xFF at line 2 is not UTF-8"):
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
    # refused where it is read, named by line and column (a 1e308 mm point is no measurement)
    assert p.returncode == 2 and "line 2, column mx_mm: 1e+308 is outside the physical range" in p.stderr, p.stderr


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
    assert p.returncode == 2 and f"'{out}': File too large" in p.stderr and "Traceback" not in p.stderr
    assert out.read_text() == "keep me\n"
    assert [f.name for f in tmp_path.iterdir()] == ["id.csv"]  # no temporary file left


def test_sigterm_during_a_write_lands_after_it_and_leaves_no_temporary_file(tmp_path):
    """A write holds SIGTERM back (elmcal.io.signals_deferred): the kill lands when the file is
    complete -- never a partial file, never a hidden .NAME.*.tmp beside it."""
    import subprocess
    import sys

    out = tmp_path / "out.csv"
    out.write_text("old\n")
    code = ("import os, signal\nfrom elmcal import io\nsignal.signal(signal.SIGTERM, signal.SIG_DFL)\n"
            f"with io.atomic_path({str(out)!r}) as tmp:\n    f = open(tmp, 'w'); f.write('complete')\n"
            "    os.kill(os.getpid(), signal.SIGTERM)\n    f.write(' and whole\\n'); f.close()\n"
            "import time; time.sleep(5)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30)
    assert p.returncode == -15, p.stderr
    assert sorted(x.name for x in tmp_path.iterdir()) == ["out.csv"] and out.read_text() == "complete and whole\n"


# --- calibration files that mean nothing -------------------------------------------------------

@pytest.fixture(scope="module")
def ur10cal(tmp_path_factory):
    """A UR10-twin calibration (joint harmonics or kinematic), its data and a targets file."""
    d = tmp_path_factory.mktemp("ur10cal")
    assert run("simulate", "--robot", "ur10", "--poses", "200", "-o", d / "id.csv", "--quiet").returncode == 0
    p = run("calibrate", d / "id.csv", "--robot", "ur10", "-o", d / "cal.json", "--quiet")
    assert p.returncode == 0, p.stderr
    (d / "targets.csv").write_text("x_mm,y_mm,z_mm\n0,700,400\n100,650,500\n")
    return d


def _edited(src, dst, edit):
    import json

    j = json.loads(src.read_text())
    edit(j)
    dst.write_text(json.dumps(j))
    return dst


def _nested(depth):
    v = 1.0
    for _ in range(depth):
        v = [v]
    return v


def _deep_text(src, dst, depth):
    """The file with report.deep holding `depth` nested arrays (written as text: json.dumps recurses)."""
    import json

    j = json.loads(src.read_text())
    j["report"]["deep"] = "@DEEP@"
    dst.write_text(json.dumps(j).replace('"@DEEP@"', "[" * depth + "1" + "]" * depth))
    return dst


@pytest.mark.parametrize("depth", [80, 3000, 200000])
def test_a_deeply_nested_calibration_file_is_named_everywhere(ur10cal, tmp_path, depth):
    bad = _deep_text(ur10cal / "cal.json", tmp_path / "deep.json", depth)
    for cmd in (("evaluate", bad, ur10cal / "id.csv"), ("compensate", bad, ur10cal / "targets.csv", "-o", tmp_path / "c.csv"),
                ("export-pdl", bad, ur10cal / "targets.csv", "-o", tmp_path / "p.pdl"),
                ("report", bad, ur10cal / "id.csv", "-o", tmp_path / "rep")):
        p = run(*cmd)
        assert p.returncode == 2 and "nest" in p.stderr and "Traceback" not in p.stderr, (cmd[0], p.stderr[-300:])
    assert not (tmp_path / "c.csv").exists() and not (tmp_path / "p.pdl").exists()
    from test_controller import BIN

    if BIN.exists():
        c = subprocess.run([str(BIN), "--model", str(bad), "--targets", str(ur10cal / "targets.csv"), "--fast"],
                           capture_output=True, text=True)
        assert c.returncode == 2 and "nest" in c.stderr, c.stderr[-300:]


@pytest.mark.parametrize("field, value", [
    ("cv", "a string"), ("cv", [1, 2]), ("holdout", None), ("identification", [1]), ("folds", {"a": 1}),
    ("joint_errors", "x"), ("n", "many"), ("chosen", 3), ("cv.kinematic.rms_mm", "small"),
    ("identification.correlations", {"r": 1})])
def test_wrong_types_in_the_report_section_are_named(ur10cal, tmp_path, field, value):
    def edit(j):
        at = j["report"]
        *head, last = field.split(".")
        for k in head:
            at = at[k]
        at[last] = value
    bad = _edited(ur10cal / "cal.json", tmp_path / "t.json", edit)
    p = run("report", bad, ur10cal / "id.csv", "-o", tmp_path / "rep")
    assert p.returncode == 2 and f"field 'report.{field.split('.')[0]}" in p.stderr and "Traceback" not in p.stderr, \
        p.stderr[-400:]


@pytest.mark.parametrize("edit, field", [
    (lambda j: j["kinematics"]["parameters"][0].update(value_m=1e300), "kinematics.parameters[0]"),
    (lambda j: [p.update(value_rad=1e300) for p in j["kinematics"]["parameters"] if "value_rad" in p], "kinematics.parameters"),
    (lambda j: j["registration"]["T_meas_base_m"][0].__setitem__(3, 5000.0), "registration.T_meas_base_m"),
    (lambda j: j["registration"]["T_tip_tool_m"][2].__setitem__(3, -1e6), "registration.T_tip_tool_m"),
    (lambda j: j["kinematics"]["parameters"][0].update(std_m=-1.0), "kinematics.parameters[0]"),
])
def test_absurd_calibration_content_is_refused_before_any_command(ur10cal, tmp_path, edit, field):
    bad = _edited(ur10cal / "cal.json", tmp_path / "a.json", edit)
    with pytest.raises(elmcal.InputError, match=re.escape(field)):
        elmcal.core.Calibration.load(str(bad))
    p = run("compensate", bad, ur10cal / "targets.csv", "-o", tmp_path / "c.csv")
    assert p.returncode == 2 and field in p.stderr and not (tmp_path / "c.csv").exists(), p.stderr


def test_absurd_residual_domains_and_weights_are_refused(tmp_path):
    """A learned residual: its domain ordered and non-empty, its output within reason."""
    import json

    d = tmp_path
    assert run("simulate", "--twin", "thesis", "--poses", "80", "-o", d / "id.csv").returncode == 0
    assert run("fit", d / "id.csv", "-o", d / "m.json", "--robot", "ns12-185", "--inputs", "joints").returncode == 0
    good = json.loads((d / "m.json").read_text())
    cases = {
        "lower above upper": (lambda r: r["domain"].update(lower=[v + 1e3 for v in r["domain"]["upper"]]),
                              "residual.domain"),
        "no samples": (lambda r: r["domain"].update(samples=[]), "residual.domain.samples"),
        "huge weights": (lambda r: r["model"].update(output_weights=[[1e300] * len(w) for w in r["model"]["output_weights"]]),
                         "m from the nominal"),
    }
    for name, (edit, needle) in cases.items():
        j = json.loads(json.dumps(good))
        edit(j["residual"])
        (d / "bad.json").write_text(json.dumps(j))
        p = run("compensate", d / "bad.json", d / "id.csv", "-o", d / "c.csv")
        assert p.returncode == 2 and needle in p.stderr and not (d / "c.csv").exists(), (name, p.stderr)


# --- measurements that cannot be right ----------------------------------------------------------

def test_headers_of_the_measured_frame_in_any_spelling(sim, tmp_path):
    body = (sim / "id.csv").read_text()
    for header in ("#measured_frame: tracker", "# Measured_Frame: Tracker", "#  MEASURED FRAME :tracker"):
        (tmp_path / "t.csv").write_text(header + "\n" + body)
        p = run("fit", tmp_path / "t.csv", "-o", tmp_path / "m.json")
        assert p.returncode == 2 and "tracker's frame" in p.stderr, (header, p.stderr)


@pytest.mark.parametrize("token", ["1_000", "0x10", "١٢", "1e", "--1", "1.2.3", "Infinity", "nan"])
def test_numbers_are_plain_decimals_everywhere(sim, tmp_path, token):
    lines = (sim / "id.csv").read_text().splitlines()
    head = next(i for i, ln in enumerate(lines) if ln.startswith("pose,"))
    cols = lines[head].split(",")
    row = lines[head + 1].split(",")
    row[cols.index("mx_mm")] = token
    lines[head + 1] = ",".join(row)
    (tmp_path / "n.csv").write_text("\n".join(lines) + "\n")
    p = run("evaluate", sim / "m.json", tmp_path / "n.csv")
    assert p.returncode == 2 and f"line {head + 2}, column mx_mm" in p.stderr and "Traceback" not in p.stderr, p.stderr


def test_a_huge_bad_line_is_excerpted_and_binary_is_escaped(sim, tmp_path):
    lines = (sim / "id.csv").read_text().splitlines()
    head = next(i for i, ln in enumerate(lines) if ln.startswith("pose,"))
    cols = lines[head].split(",")
    for junk in ("x" * 1_000_000, "\x1b[31m\x07\x00garbage\x7f"):
        row = lines[head + 1].split(",")
        row[cols.index("mx_mm")] = junk
        (tmp_path / "j.csv").write_text("\n".join(lines[:head + 1] + [",".join(row)] + lines[head + 2:]) + "\n")
        p = run("evaluate", sim / "m.json", tmp_path / "j.csv")
        assert p.returncode == 2 and len(p.stderr) < 600, len(p.stderr)
        assert not any(ord(c) < 32 and c != "\n" for c in p.stderr), repr(p.stderr)


# --- the command line ---------------------------------------------------------------------------

@pytest.mark.parametrize("value", ["nan,0,0", "inf,0,0", "0,1e300,0", "0,0,-1e5", "1,2", "a,b,c"])
def test_a_tool_start_that_is_no_point_is_named(sim, tmp_path, value):
    p = run("calibrate", sim / "id.csv", "--robot", "ns12-185", "--tool-start", value, "-o", tmp_path / "c.json")
    assert p.returncode == 2 and "--tool-start" in p.stderr and not (tmp_path / "c.json").exists(), p.stderr


@pytest.mark.parametrize("byte", [b"\xff", b"\xc3\x28", b"\xed\xa0\x80", b"\xf8\x88\x80\x80\x80"])
def test_a_urdf_that_is_not_utf8_is_named(tmp_path, byte):
    text = Path(elmcal.preset_path("ur10")).read_bytes().replace(b'name="ur10"', b'name="ur' + byte + b'10"', 1)
    (tmp_path / "r.urdf").write_bytes(text)
    p = run("info", "--robot", tmp_path / "r.urdf")
    assert p.returncode == 2 and "is not UTF-8" in p.stderr and "Traceback" not in p.stderr, p.stderr


def test_ctrl_c_during_calibrate_is_one_line_and_leaves_nothing(tmp_path):
    import signal
    import time

    assert run("simulate", "--robot", "ur10", "--poses", "1500", "-o", tmp_path / "id.csv", "--quiet").returncode == 0
    p = subprocess.Popen([sys.executable, "-m", "elmcal", "calibrate", str(tmp_path / "id.csv"), "--robot", "ur10",
                          "-o", str(tmp_path / "cal.json")], stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    seen = []  # interrupted inside the folds' work: when the first fold reports (not after a fixed time:
    for line in p.stderr:  # calibrate got faster than any fixed sleep)
        seen.append(line)
        if "fold 1/" in line:
            break
    time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    err = "".join(seen) + err
    assert p.returncode == 130, err[-500:]
    assert err.strip().splitlines()[-1] == "elmcal: interrupted" and "Traceback" not in err, err[-500:]
    assert sorted(x.name for x in tmp_path.iterdir()) == ["id.csv"]


# --- outputs that are not regular files ---------------------------------------------------------

def _targets(sim):
    return sim / "id.csv"


def test_outputs_write_through_devices_fifos_and_symlinks(sim, tmp_path):
    import os
    import stat
    import threading

    null = tmp_path / "null"
    os.mknod(null, stat.S_IFCHR | 0o666, os.makedev(1, 3))  # a /dev/null of our own
    full = tmp_path / "full"
    os.mknod(full, stat.S_IFCHR | 0o666, os.makedev(1, 7))  # a /dev/full of our own
    for cmd in (("compensate", sim / "m.json", _targets(sim)), ("export-pdl", sim / "m.json", _targets(sim))):
        p = run(*cmd, "-o", null)
        assert p.returncode == 0 and stat.S_ISCHR(os.stat(null).st_mode), p.stderr
        p = run(*cmd, "-o", full)
        assert p.returncode == 2 and "No space left on device" in p.stderr and stat.S_ISCHR(os.stat(full).st_mode), \
            p.stderr
    # a FIFO receives the bytes
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    got = []
    def read_fifo():
        with open(fifo, "rb") as f:
            got.append(f.read())
    reader = threading.Thread(target=read_fifo)
    reader.start()
    p = run("compensate", sim / "m.json", _targets(sim), "-o", fifo)
    reader.join(timeout=60)
    assert p.returncode == 0 and got and b"pose,status" in got[0] and stat.S_ISFIFO(os.stat(fifo).st_mode)
    # a symlink stays a link; its target gets the new content
    target = tmp_path / "real.csv"
    target.write_text("old\n")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    p = run("compensate", sim / "m.json", _targets(sim), "-o", link)
    assert p.returncode == 0 and link.is_symlink() and "pose,status" in target.read_text()


def test_the_controller_never_writes_over_its_inputs(sim, tmp_path):
    from test_controller import BIN

    if not BIN.exists():
        pytest.skip("controller not built")
    for victim in ("targets", "model"):
        t = tmp_path / "t.csv"
        t.write_text("x_mm,y_mm,z_mm\n1000,-100,800\n")
        m = tmp_path / "m.json"
        m.write_bytes((sim / "m.json").read_bytes())
        before = {f: f.read_bytes() for f in (t, m)}
        out = t if victim == "targets" else m
        c = subprocess.run([str(BIN), "--robot", "ns12-185", "--model", str(m), "--targets", str(t), "--fast",
                            "--output", str(out)], capture_output=True, text=True)
        assert c.returncode == 2 and "input" in c.stderr, c.stderr
        assert {f: f.read_bytes() for f in (t, m)} == before


# --- the report folder is one unit --------------------------------------------------------------

def test_a_report_folder_is_replaced_as_a_unit(ur10cal, tmp_path):
    rep = tmp_path / "rep"
    # a calibration with joint harmonics, then a kinematic one into the same folder: its old
    # joint-error figure goes, nothing of the first stays
    pj = run("calibrate", ur10cal / "id.csv", "--robot", "ur10", "-o", tmp_path / "h.json", "--candidates",
             "joint_harmonics", "--quiet")
    assert pj.returncode == 0, pj.stderr
    pk = run("calibrate", ur10cal / "id.csv", "--robot", "ur10", "-o", tmp_path / "k.json", "--candidates",
             "kinematic", "--quiet")
    assert pk.returncode == 0
    assert run("report", tmp_path / "h.json", ur10cal / "id.csv", "-o", rep).returncode == 0
    first = {f.name for f in rep.iterdir()}
    (rep / "notes.txt").write_text("mine\n")  # the user's own file stays
    assert run("report", tmp_path / "k.json", ur10cal / "id.csv", "-o", rep).returncode == 0
    second = {f.name for f in rep.iterdir()}
    assert "report.html" in second and "notes.txt" in second and not any(n.startswith(".elmcal") for n in second)
    import json

    has_harmonics = any(h["harmonics"] >= 0 for h in json.loads((tmp_path / "h.json").read_text())["joint_errors"]["joints"])
    if has_harmonics:
        assert "joint_errors.png" in first
    assert "joint_errors.png" not in second


def test_calibrate_checks_its_report_folder_before_any_work(ur10cal, tmp_path):
    (tmp_path / "afile").write_text("x")
    p = run("calibrate", ur10cal / "id.csv", "--robot", "ur10", "-o", tmp_path / "c.json", "--report",
            tmp_path / "afile" / "rep")
    assert p.returncode == 2 and "report folder" in p.stderr and not (tmp_path / "c.json").exists(), p.stderr


# --- resources ----------------------------------------------------------------------------------

def test_fit_ends_at_once_on_sigterm_and_leaves_nothing(tmp_path):
    import os
    import signal
    import time

    rng = np.random.default_rng(0)
    n = 60000
    X = rng.uniform([800, -400, 400], [1400, 400, 1200], (n, 3))
    E = np.column_stack([0.3 * np.sin(X[:, 0] / 200), 0.2 * np.cos(X[:, 1] / 150), 0.1 * np.sin(X[:, 2] / 300)])
    M.write(tmp_path / "big.csv", xyz_mm=X, measured_mm=X + E)
    p = subprocess.Popen([sys.executable, "-m", "elmcal", "fit", str(tmp_path / "big.csv"), "-o",
                          str(tmp_path / "m.json")], stderr=subprocess.PIPE, text=True)
    time.sleep(6.0)  # reading done, in the core's selection or fit
    assert p.poll() is None
    t0 = time.perf_counter()
    p.send_signal(signal.SIGTERM)
    p.communicate(timeout=30)
    assert time.perf_counter() - t0 < 1.0
    assert p.returncode == -signal.SIGTERM
    assert sorted(x.name for x in tmp_path.iterdir()) == ["big.csv"]
    assert not [f for f in os.listdir(tmp_path) if f.startswith(".")]
