"""Hardening round 4 (#28): each class of bad input with generated cases, answered by a named error
(exit code 2) before any work, and nothing written or replaced."""
import itertools
import re
import os
import subprocess
import sys

import numpy as np
import pytest

import elmcal
from elmcal.data import measurements as M


def run(*a, cwd=None):
    return subprocess.run([sys.executable, "-m", "elmcal", *map(str, a)], capture_output=True, text=True, cwd=cwd)


@pytest.fixture(scope="module")
def twin(tmp_path_factory):
    d = tmp_path_factory.mktemp("twin")
    assert run("simulate", "--robot", "ur10", "--poses", "60", "--seed", "3", "-o", d / "id.csv", "--quiet").returncode == 0
    return d


def _spellings(folder, name):
    """Ways to name the same file: relative, ./, absolute, through '..', through a symlink to the folder."""
    link = folder / "link"
    if not link.exists():
        os.symlink(folder, link)
    return [name, f"./{name}", str(folder / name), f"../{folder.name}/{name}", f"link/{name}"]


# --- outputs compared by resolved path, with each other and with every input -------------------

@pytest.mark.parametrize("a,b", list(itertools.product(range(5), range(5)))[::3])
def test_two_outputs_that_are_one_file_are_refused_before_any_work(twin, tmp_path, a, b):
    (tmp_path / "id.csv").write_bytes((twin / "id.csv").read_bytes())
    s = _spellings(tmp_path, "out.csv")
    p = run("plan", "--robot", "ur10", "--poses", "30", "--pool-size", "200", "-o", s[a], "--pdl", s[b], cwd=tmp_path)
    assert p.returncode == 2 and "are the same file" in p.stderr, p.stderr
    assert not (tmp_path / "out.csv").exists()
    s = _spellings(tmp_path, "c.json")
    p = run("calibrate", "id.csv", "--robot", "ur10", "-o", s[a], "--urdf", s[b], cwd=tmp_path)
    assert p.returncode == 2 and "are the same file" in p.stderr, p.stderr
    assert not (tmp_path / "c.json").exists()


@pytest.mark.parametrize("k", range(5))
def test_an_output_that_is_an_input_is_refused_whatever_its_spelling(twin, tmp_path, k):
    (tmp_path / "id.csv").write_bytes((twin / "id.csv").read_bytes())
    before = (tmp_path / "id.csv").read_bytes()
    s = _spellings(tmp_path, "id.csv")
    p = run("calibrate", "id.csv", "--robot", "ur10", "-o", "c.json", "--urdf", s[k], cwd=tmp_path)
    assert p.returncode == 2 and "is the input" in p.stderr, p.stderr
    assert (tmp_path / "id.csv").read_bytes() == before and not (tmp_path / "c.json").exists()


@pytest.mark.parametrize("inner", ["R/report.html", "./R/c.json", "R/sub/../c.json"])
def test_an_output_inside_the_report_folder_is_refused(twin, tmp_path, inner):
    (tmp_path / "id.csv").write_bytes((twin / "id.csv").read_bytes())
    (tmp_path / "R").mkdir()
    (tmp_path / "R" / "sub").mkdir()
    p = run("calibrate", "id.csv", "--robot", "ur10", "-o", inner, "--report", "R", cwd=tmp_path)
    assert p.returncode == 2 and "lies in the folder --report" in p.stderr, p.stderr


def test_an_output_that_is_a_folder_or_in_a_missing_one_is_refused(twin, tmp_path):
    (tmp_path / "dir").mkdir()
    for out, what in (("dir", "is a folder"), ("nope/c.json", "does not exist")):
        p = run("calibrate", twin / "id.csv", "--robot", "ur10", "-o", tmp_path / "c.json", "--urdf", tmp_path / out)
        assert p.returncode == 2 and what in p.stderr and "--urdf" in p.stderr, p.stderr
        assert not (tmp_path / "c.json").exists()
    p = run("plan", "--robot", "ur10", "--poses", "30", "--pool-size", "200", "-o", tmp_path / "p.csv", "--pdl", tmp_path / "dir")
    assert p.returncode == 2 and "is a folder" in p.stderr and not (tmp_path / "p.csv").exists(), p.stderr


# --- duplicate header names -------------------------------------------------------------------

def _raw_table(n=15, extra="", pose=lambda i: str(i + 1)):
    head = "id;q1;q2;q3;q4;q5;q6;X;Y;Z" + extra
    rows = [";".join([pose(i)] + [f"{0.1 * i + j:.3f}" for j in range(6)] + [f"{1000 + i}.5", "2.5", "700.25"])
            + "".join(";9" for _ in extra.split(";")[1:]) for i in range(n)]
    return head + "\n" + "\n".join(rows) + "\n"


SPEC = "pose=id,j1_deg=q1,j2_deg=q2,j3_deg=q3,j4_deg=q4,j5_deg=q5,j6_deg=q6,mx_mm=X,my_mm=Y,mz_mm=Z"


@pytest.mark.parametrize("dup", ["X", "q3", "id", "Z"])
def test_a_mapped_column_named_twice_in_the_header_is_refused(tmp_path, dup):
    f = tmp_path / "t.csv"
    f.write_text(_raw_table(extra=f";{dup}"))
    p = run("convert", "--from", "csv", f, "--columns", SPEC, "-o", tmp_path / "m.csv")
    assert p.returncode == 2 and f"names '{dup}' 2 times" in p.stderr and "#11" in p.stderr, p.stderr
    assert not (tmp_path / "m.csv").exists()
    # named by its position, the column meant is taken
    spec = SPEC.replace(f"={dup},", "=#11,") if f"={dup}," in SPEC else SPEC.replace(f"={dup}", "=#11")
    p = run("convert", "--from", "csv", f, "--columns", spec, "-o", tmp_path / "m.csv")
    assert p.returncode == 0, p.stderr


def test_an_unmapped_duplicate_is_no_error(tmp_path):
    f = tmp_path / "t.csv"
    f.write_text(_raw_table(extra=";note;note"))
    assert run("convert", "--from", "csv", f, "--columns", SPEC, "-o", tmp_path / "m.csv").returncode == 0


# --- pose ids: validated, never rewritten -----------------------------------------------------

BAD_IDS = ["a,b", 'say "hi"', "tab\there", "x" * 65, "bell\x07", " "]


@pytest.mark.parametrize("pid", BAD_IDS)
def test_a_pose_id_that_no_reader_could_read_back_is_refused_on_writing(tmp_path, pid):
    with pytest.raises(elmcal.InputError, match="pose id|pose 2"):
        M.write(tmp_path / "m.csv", joints=np.zeros((3, 6)), measured_mm=np.ones((3, 3)) * 500,
                pose=["1", pid, "3"])
    assert not (tmp_path / "m.csv").exists()


@pytest.mark.parametrize("pid", ["y" * 41, "z" * 64, "pose-" + "9" * 59, "äöü-ĳ-漢字"])
def test_long_and_unicode_pose_ids_are_kept_as_they_are(tmp_path, pid):
    f = tmp_path / "t.csv"
    f.write_text(_raw_table(pose=lambda i: f"{pid[:60]}{i:02d}" if len(pid) > 60 else f"{pid}{i}"))
    p = run("convert", "--from", "csv", f, "--columns", SPEC, "-o", tmp_path / "m.csv")
    ids = M.read(tmp_path / "m.csv")["pose"] if p.returncode == 0 else None
    if len(pid[:60]) + 2 > 64 and len(pid) > 60:
        assert p.returncode == 0 and all(len(x) <= 64 for x in ids)
    else:
        assert p.returncode == 0, p.stderr
    assert len(set(ids)) == 15  # distinct ids stay distinct (they were cut to one excerpt)


@pytest.mark.parametrize("pid", ["w" * 65, "w" * 200, "a\"b"])
def test_a_pose_id_too_long_or_quoted_in_a_source_table_is_refused_by_line(tmp_path, pid):
    f = tmp_path / "t.csv"
    f.write_text(_raw_table(pose=lambda i: pid if i == 4 else str(i)))
    p = run("convert", "--from", "csv", f, "--columns", SPEC, "-o", tmp_path / "m.csv")
    assert p.returncode == 2 and "line 6" in p.stderr and "pose id" in p.stderr, p.stderr
    assert not (tmp_path / "m.csv").exists()


# --- plan --pool: the checks calibrate makes ---------------------------------------------------

def _pool(path, Q_deg):
    M.write(path, joints=np.radians(Q_deg), pose=[str(i + 1) for i in range(len(Q_deg))])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_pool_in_radians_is_refused(tmp_path, seed):
    rng = np.random.default_rng(seed)
    Q = rng.uniform(-2.5, 2.5, (200, 6))  # radians in columns labelled _deg
    _pool(tmp_path / "pool.csv", Q)
    p = run("plan", "--robot", "ur10", "--pool", tmp_path / "pool.csv", "--poses", "30", "-o", tmp_path / "p.csv")
    assert p.returncode == 2 and "look like radians" in p.stderr and not (tmp_path / "p.csv").exists(), p.stderr


@pytest.mark.parametrize("distinct", [1, 3, 20])
def test_a_pool_of_too_few_configurations_is_refused(tmp_path, distinct):
    rng = np.random.default_rng(distinct)
    Q = np.tile(rng.uniform(-120, 120, (distinct, 6)), (200 // distinct + 1, 1))[:200]
    _pool(tmp_path / "pool.csv", Q)
    p = run("plan", "--robot", "ur10", "--pool", tmp_path / "pool.csv", "--poses", "30", "-o", tmp_path / "p.csv")
    assert p.returncode == 2 and f"only {distinct} distinct" in p.stderr and not (tmp_path / "p.csv").exists(), p.stderr


# --- names from files drawn as text ---------------------------------------------------------------

@pytest.mark.parametrize("name", ["pan$^{$_joint", "$x^$", "a$\\frac$b", "$$", "elbow_$joint"])
def test_joints_named_like_formulas_are_drawn_as_text_in_the_figures(tmp_path, name):
    # a URDF joint named like a broken formula ended `calibrate --report` in a mathtext traceback
    # after the whole fit (the calibration lost with it): every figure's text is text
    from elmcal.report import figures as F

    q = np.linspace(-90, 90, 50)
    g = {"joint_curves": [(name, q, 0.1 * np.sin(np.radians(q)), (-80.0, 80.0), 2.0)] * 2}
    entry = F.joint_curves(g, str(tmp_path))
    assert entry is not None and (tmp_path / "joint_errors.png").stat().st_size > 1000


# --- programs for the robot at hand ------------------------------------------------------------------

@pytest.mark.parametrize("name,fmt", [("ur10", "urscript"), ("ur5e", "urscript"), ("UR16e", "urscript"), ("ur3", "urscript"),
                                      ("ns12-185", "pdl2"), ("NJ220", "pdl2"), ("comau_racer", "pdl2"),
                                      ("wam7", "csv"), ("fr3", "csv"), ("tiago_arm", "csv"), ("urdf_robot", "csv")])
def test_the_program_format_follows_the_robot(name, fmt):
    from elmcal.control import programs

    assert programs.vendor_format(name) == fmt


@pytest.fixture(scope="module")
def ur10cal(tmp_path_factory):
    d = tmp_path_factory.mktemp("ur10cal")
    assert run("simulate", "--robot", "ur10", "--poses", "300", "-o", d / "id.csv", "--quiet").returncode == 0
    assert run("calibrate", d / "id.csv", "--robot", "ur10", "--quiet", "-o", d / "cal.json").returncode == 0
    assert run("simulate", "--robot", "ur10", "--poses", "25", "--seed", "7", "-o", d / "t.csv", "--quiet").returncode == 0
    return d


def test_urscript_of_the_compensated_targets_reads_back_as_compensate_s_joints(ur10cal, tmp_path):
    from elmcal.control import programs

    d = ur10cal
    p = run("export", d / "cal.json", d / "t.csv", "-o", tmp_path / "c.script", "--json")
    assert p.returncode == 0, p.stderr
    assert '"format": "urscript"' in p.stdout
    assert run("compensate", d / "cal.json", d / "t.csv", "-o", tmp_path / "c.csv").returncode == 0
    want = np.degrees(M.read_commands(tmp_path / "c.csv")["joints"])
    got = programs.read_urscript_joints((tmp_path / "c.script").read_text())
    assert got.shape == want.shape == (25, 6)
    np.testing.assert_allclose(got, want, atol=1e-6)  # 9 decimals of a radian: the joints as computed
    text = (tmp_path / "c.script").read_text()
    assert text.count("movej(") == 25 and "def elmcal_compensated():" in text and text.rstrip().endswith("elmcal_compensated()")


def test_urscript_of_a_plan_reads_back_as_the_plan_s_joints(tmp_path):
    from elmcal.control import programs

    p = run("plan", "--robot", "ur10", "--poses", "30", "--pool-size", "300", "-o", tmp_path / "p.csv", "--program",
            tmp_path / "p.script")
    assert p.returncode == 0 and "p.script" in p.stdout, p.stderr
    np.testing.assert_allclose(programs.read_urscript_joints((tmp_path / "p.script").read_text()),
                               np.degrees(M.read(tmp_path / "p.csv")["joints"]), atol=1e-5)  # the CSV has 6 decimals


def test_pdl2_for_a_robot_that_is_no_comau_needs_asking_for(ur10cal, tmp_path):
    d = ur10cal
    p = run("export-pdl", d / "cal.json", d / "t.csv", "-o", tmp_path / "p.pdl")
    assert p.returncode == 2 and "Universal Robots" in p.stderr and "--format pdl2" in p.stderr, p.stderr
    assert not (tmp_path / "p.pdl").exists()
    p = run("plan", "--robot", "ur10", "--poses", "30", "--pool-size", "300", "-o", tmp_path / "p.csv", "--pdl", tmp_path / "p.pdl")
    assert p.returncode == 2 and "--format pdl2" in p.stderr and not (tmp_path / "p.csv").exists(), p.stderr
    p = run("export", d / "cal.json", d / "t.csv", "-o", tmp_path / "p.pdl", "--format", "pdl2")
    assert p.returncode == 0 and (tmp_path / "p.pdl").read_text().startswith("PROGRAM elmcal_compensated")
    p = run("export", d / "cal.json", d / "t.csv", "-o", tmp_path / "j.csv", "--format", "csv")
    assert p.returncode == 0 and np.degrees(M.read_commands(tmp_path / "j.csv")["joints"]).shape == (25, 6)


# --- the hints a user needs ------------------------------------------------------------------------

@pytest.mark.parametrize("bound", ["0.005", "0.02"])
def test_a_clamp_names_the_correction_it_needed_and_the_option(ur10cal, tmp_path, bound):
    d = ur10cal
    p = run("compensate", d / "cal.json", d / "t.csv", "-o", tmp_path / "c.csv", "--max-correction", bound)
    assert p.returncode == 0, p.stderr
    st = M.read_commands(tmp_path / "c.csv")["status"]
    n = sum(s == "clamped" for s in st)
    assert n > 0 and f"{n} target(s) clamped at {float(bound):g} mm: they needed up to" in p.stderr, p.stderr
    assert "--max-correction" in p.stderr
    need = float(p.stderr.split("needed up to ")[1].split(" mm")[0])
    assert need > float(bound)  # what it needed is more than the bound it was held to
    p = run("compensate", d / "cal.json", d / "t.csv", "-o", tmp_path / "c.csv")
    assert "clamped" not in p.stderr


# --- long core calls end on Ctrl-C within a second ------------------------------------------------------

def test_ctrl_c_during_the_planner_ends_it_at_once_and_leaves_nothing(tmp_path):
    import signal
    import time

    rng = np.random.default_rng(0)
    M.write(tmp_path / "pool.csv", joints=np.radians(rng.uniform([-170, -150, -150, -170, -170, -170],
                                                                [170, -30, 150, 170, 170, 170], (6000, 6))))
    p = subprocess.Popen([sys.executable, "-m", "elmcal", "plan", "--robot", "ur10", "--pool", str(tmp_path / "pool.csv"),
                          "--target-mm", "0.02", "--floor", "none", "-o", str(tmp_path / "p.csv")],
                         stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    seen = []
    for line in p.stderr:  # inside the C++ planner: its first progress report
        seen.append(line)
        if "choosing poses" in line:
            break
    time.sleep(0.3)
    t = time.perf_counter()
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    waited = time.perf_counter() - t
    assert p.returncode == 130 and waited < 1.0, (p.returncode, waited, "".join(seen)[-300:], err[-300:])
    assert err.strip().splitlines()[-1] == "elmcal: interrupted" and "Traceback" not in err
    assert sorted(x.name for x in tmp_path.iterdir()) == ["pool.csv"]


# --- a calibration file's content: counts bounded, angles and flags range-checked, the robot's fields
#     the URDF's -------------------------------------------------------------------------------------------

def _edited(ur10cal, tmp_path, edit):
    import json

    j = json.loads((ur10cal / "cal.json").read_text())
    edit(j)
    f = tmp_path / "edited.json"
    f.write_text(json.dumps(j))
    return f


def _refs(n):
    return lambda j: j.__setitem__("reference_joints_rad", [j["reference_joints_rad"][0]] * n)


@pytest.mark.parametrize("edit,field,what", [
    (_refs(501), "reference_joints_rad", "at most 500"),
    (_refs(5000), "reference_joints_rad", "at most 500"),
    (lambda j: j["cell"].__setitem__("orientation_zyz_deg", [0, 2e5, 0]), "cell.orientation_zyz_deg", "beyond"),
    (lambda j: j["cell"].__setitem__("orientation_zyz_deg", [-1e6, 0, 0]), "cell.orientation_zyz_deg", "beyond"),
    (lambda j: j["cell"].__setitem__("cnfg", "QQ"), "cell.cnfg", "Q"),
    (lambda j: j["cell"].__setitem__("cnfg", "T4:99999999999"), "cell.cnfg", "range"),
    (lambda j: j["robot"].__setitem__("dof", 7), "robot.dof", "6 joints"),
    (lambda j: j["robot"]["joint_names"].reverse(), "robot.joint_names[0]", "wrist_3_joint"),
    (lambda j: j["robot"].__setitem__("joint_names", ["a"]), "robot.joint_names", "6 joint names"),
])
def test_a_calibration_file_s_content_is_bounded_and_checked_by_field(ur10cal, tmp_path, edit, field, what):
    f = _edited(ur10cal, tmp_path, edit)
    with pytest.raises(elmcal.InputError, match=r"field '" + re.escape(field) + r"'.*" + re.escape(what) + "|" +
                       re.escape(what) + r".*field '" + re.escape(field)):
        elmcal.core.Calibration.load(str(f))
    p = run("compensate", f, ur10cal / "t.csv", "-o", tmp_path / "c.csv")
    assert p.returncode == 2 and field.split("[")[0] in p.stderr and not (tmp_path / "c.csv").exists(), p.stderr


def test_a_file_at_the_bounds_loads(ur10cal, tmp_path):
    f = _edited(ur10cal, tmp_path, _refs(500))
    assert elmcal.core.Calibration.load(str(f)).reference_joints.shape[0] == 500


# --- every numeric option parsed strictly ------------------------------------------------------------

NOT_PLAIN = ["1_000", "0x10", "inf", "nan", "1e400", "\u0663", "5 ", "--"]


@pytest.mark.parametrize("bad", NOT_PLAIN)
@pytest.mark.parametrize("cmd,opt", [
    (["plan", "--robot", "ur10", "--poses", "30"], "--noise-mm"),
    (["plan", "--robot", "ur10", "--poses", "30"], "--within"),
    (["plan", "--robot", "ur10", "--poses", "30"], "--floor"),
    (["plan", "--robot", "ur10", "--poses", "30"], "--link-radius"),
    (["plan", "--robot", "ur10"], "--poses"),
    (["simulate", "--robot", "ur10"], "--dropout"),
    (["simulate", "--robot", "ur10"], "--poses"),
])
def test_a_numeric_option_takes_plain_decimals_only(tmp_path, capsys, cmd, opt, bad):
    # in-process (the parser is what is tested; 56 interpreter start-ups cost the suite ~10 s):
    # a trailing space, an Arabic-Indic digit: no plain decimal
    from elmcal.cli import build_parser

    with pytest.raises(SystemExit) as e:
        build_parser().parse_args([*cmd, opt, bad, "-o", str(tmp_path / "o.csv")])
    err = capsys.readouterr().err
    assert e.value.code == 2 and opt in err and "Traceback" not in err, (opt, bad, err[-300:])
    assert not (tmp_path / "o.csv").exists()
