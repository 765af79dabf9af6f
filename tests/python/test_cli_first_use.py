"""The command line as a new user meets it in the first hour: each test is a command exactly as the
docs write it."""
import argparse
import json
import os
import pty
import stat
import subprocess
from pathlib import Path
import sys
import threading

import pytest

from elmcal.cli import build_parser


def run(*args, **kw):
    return subprocess.run([sys.executable, "-m", "elmcal", *map(str, args)], capture_output=True, text=True, **kw)


def on_terminal(args, stdout=None):
    """Run elmcal with stderr (and stdout, unless given) on a pseudo-terminal; returns the
    CompletedProcess and the bytes the terminal received."""
    master, slave = pty.openpty()
    chunks = []

    def drain():  # read while it runs (a full pty buffer would block the writer)
        while True:
            try:
                c = os.read(master, 65536)
            except OSError:
                return
            if not c:
                return
            chunks.append(c)
    reader = threading.Thread(target=drain)
    reader.start()
    t = subprocess.run([sys.executable, "-m", "elmcal", *args], stdout=slave if stdout is None else stdout,
                       stderr=slave, text=stdout is not None)
    os.close(slave)
    reader.join(timeout=10)
    os.close(master)
    return t, b"".join(chunks)


@pytest.fixture(scope="module")
def ipa_cal(ipa_series, ipa_calibrated):
    """The calibration of Series B (the session's, as `calibrate --json` made it); Series A was measured
    in another tracker set-up."""
    _, files = ipa_series
    out, p = ipa_calibrated[("B", "cal")]
    return Path(out), files, p


# --- guards -------------------------------------------------------------------------------------

def test_evaluate_on_another_tracker_set_up_is_refused(ipa_cal):
    cal, files, _ = ipa_cal
    p = run("evaluate", cal, files["A"])  # was: "after mean 3346.77 mm" next to "before 1.02", exit 0
    assert p.returncode == 2
    assert "does not belong to this data" in p.stderr and "--reregister N" in p.stderr
    p = run("evaluate", cal, files["A"], "--reregister", "31", "--json")
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    assert r["after"]["mean_mm"] < r["before"]["mean_mm"] < 2.0


def test_fit_on_an_unregistered_tracker_file_is_refused(ipa_series, tmp_path):
    _, files = ipa_series
    out = tmp_path / "m.json"
    p = run("fit", files["B"], "--robot", "ur10", "-o", out)  # was: "before mean 2714 mm", a model written
    assert p.returncode == 2 and not out.exists()
    assert "tracker's frame" in p.stderr and "elmcal calibrate" in p.stderr


def test_joints_outside_their_limits_exit_3():
    p = run("jnt-to-pos", "0", "500", "0", "0", "0", "0")  # A2 limit 155 deg; was: a POS, exit 0
    assert p.returncode == 3 and p.stdout == ""
    assert "joint 2 ('joint2') = 500 deg is outside its limits [-60, 155] deg" in p.stderr
    p = run("jnt-to-pos", "--no-limits", "0", "500", "0", "0", "0", "0")
    assert p.returncode == 0 and p.stdout.startswith("POS(")


# --- options ------------------------------------------------------------------------------------

def test_negative_numbers_in_comma_lists_as_the_readme_writes_them():
    a = run("pos-to-jnt", "--uframe", "-100,0,0,0,0,30", "--json", "1200", "0", "800", "0", "90", "0")
    b = run("pos-to-jnt", "--uframe=-100,0,0,0,0,30", "--json", "1200", "0", "800", "0", "90", "0")
    assert a.returncode == 0, a.stderr  # was: "expected one argument"
    assert a.stdout == b.stdout
    # a single negative number is still a value, and an option is still an option
    assert run("pos-to-jnt", "--cnfg", "W", "1200", "-100", "800", "0", "90", "0").returncode == 0


def _options(parser, path=()):
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sp in a.choices.items():
                yield from _options(sp, path + (name,))
        elif a.dest != "help":
            yield path, a


def test_every_option_says_what_it_is_and_its_default():
    missing = []
    for path, a in _options(build_parser()):
        cmd = " ".join(path)
        name = "/".join(a.option_strings) or a.dest
        if not a.help:
            missing.append(f"{cmd} {name}: no help")
        elif a.option_strings and not a.required and a.default not in (None, False) and "default" not in a.help:
            missing.append(f"{cmd} {name}: default {a.default!r} not said")
    assert not missing, "\n".join(missing)


def test_json_on_every_command_that_prints_a_result(tmp_path, ipa_series):
    _, files = ipa_series
    res = tmp_path / "tr.txt"
    res.write_text("".join(f"{0.1 * i:.3f} {i:.1f} {2 * i:.1f}\n" for i in range(30)))
    cmds = {
        "elm train": ["elm", "train", res, "--hidden", "5", "-o", tmp_path / "e.json", "--json"],
        "elm predict": ["elm", "predict", tmp_path / "e.json", res, "--json"],
        "convert": ["convert", "--from", "ipa", "../shared/data/ipa_ur10_landgraf2021/Series_B/"
                    "measurements_joint_configurations.csv", "-o", tmp_path / "b.csv", "--json"],
        "simulate": ["simulate", "--twin", "thesis", "--poses", "60", "-o", tmp_path / "s.csv", "--json"],
        "fit": ["fit", tmp_path / "s.csv", "--robot", "ns12-185", "--hidden", "8", "-o", tmp_path / "m.json",
                "--json"],
        "export-pdl": ["export-pdl", tmp_path / "m.json", tmp_path / "s.csv", "-o", tmp_path / "p.pdl", "--json"],
    }
    cwd = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    for name, c in cmds.items():
        p = run(*c, cwd=cwd)
        assert p.returncode == 0, (name, p.stderr)
        json.loads(p.stdout)  # exactly one JSON object on stdout


# --- progress -----------------------------------------------------------------------------------

def test_progress_plain_lines_off_a_terminal_bar_on_one_and_quiet(ipa_cal, tmp_path):
    cal, files, p = ipa_cal  # calibrate Series B (2-3 s), stderr not a terminal, --json
    json.loads(p.stdout)  # progress never on stdout
    lines = [ln for ln in p.stderr.splitlines() if ln.startswith("  ... calibrate: ")]
    assert any("random 2/5" in ln for ln in lines) and any("final fit" in ln for ln in lines), p.stderr
    q = run("calibrate", files["B"], "--robot", "ur10", "--tool-start", "0,0,109", "--quiet", "-o", tmp_path / "q.json")
    assert q.returncode == 0 and "..." not in q.stderr
    # the display itself: a line per stage, a bar on a terminal, nothing when quiet or quick
    import io

    from elmcal.progress import Progress

    for quiet, bar, delay, want in ((False, False, 0, "  ... job: a\n  ... job: b\n"), (True, False, 0, ""),
                                    (False, False, 60, "")):
        s = io.StringIO()
        with Progress("job", quiet=quiet, stream=s, bar=bar, delay_s=delay) as show:
            for st in ("a", "a", "b"):
                show(st, 0.5)
        assert s.getvalue() == want, (quiet, bar, delay)
    s = io.StringIO()
    with Progress("job", stream=s, bar=True, delay_s=0) as show:
        show("a", 0.5)
    assert "job: a:  50%|" in s.getvalue()
    # on a terminal: a tqdm bar (percentage and bar) on stderr
    t, err = on_terminal(["thesis", "--seeds", "6"], stdout=subprocess.PIPE)
    assert t.returncode == 0
    assert b"thesis study: seed 1/6" in err and b"%|" in err, err[-500:]  # counts from 1
    assert "%|" not in t.stdout


def test_the_result_starts_on_a_clean_line_after_the_bar():
    """stdout and stderr on one terminal: the bar is wiped before the result is printed."""
    t, raw = on_terminal(["thesis", "--seeds", "3"])
    out = raw.decode(errors="replace")
    assert t.returncode == 0
    head, sep, _ = out.partition("== Thesis study")
    assert sep, out[-300:]
    last = head.rsplit("\r", 2)  # [..., the last bar, its blanking, ""]: the cursor at column 0, the line blank
    assert head.endswith("\r") and "%|" in head and last[-2].strip() == "", repr(head[-200:])


# --- files --------------------------------------------------------------------------------------

def test_outputs_honour_the_umask(tmp_path):
    def umask022():
        os.umask(0o022)
    p = subprocess.run([sys.executable, "-m", "elmcal", "simulate", "--twin", "thesis", "--poses", "40", "-o",
                        str(tmp_path / "s.csv")], capture_output=True, text=True, preexec_fn=umask022)
    assert p.returncode == 0, p.stderr
    p = subprocess.run([sys.executable, "-m", "elmcal", "validate", "--twin", "thesis", "--poses", "60",
                        "--validation", "10", "--plots", str(tmp_path), "--model", str(tmp_path / "v.json")],
                       capture_output=True, text=True, preexec_fn=umask022)
    assert p.returncode == 0, p.stderr
    for f in ("s.csv", "v.json", "validation_thesis.png"):
        assert stat.S_IMODE(os.stat(tmp_path / f).st_mode) == 0o644, f  # was 0600 (mkstemp's)


def test_validate_leaves_no_temporary_folder(tmp_path):
    env = dict(os.environ, TMPDIR=str(tmp_path))
    p = run("validate", "--twin", "thesis", "--poses", "60", "--validation", "10", env=env)
    assert p.returncode == 0, p.stderr
    assert "not kept" in p.stdout
    assert [x.name for x in tmp_path.iterdir() if x.name.startswith("elmcal-validate-")] == []


def test_a_closed_pipe_ends_quietly():
    p = subprocess.run(f"'{sys.executable}' -m elmcal info | head -1", shell=True, capture_output=True, text=True)
    assert p.stdout.strip() and "Traceback" not in p.stderr and "BrokenPipe" not in p.stderr


def test_units_in_every_stored_parameter_key(ipa_cal):
    cal, _, _ = ipa_cal
    d = json.loads(cal.read_text())
    for prm in d["kinematics"]["parameters"]:
        keys = {k for k in prm if k.startswith(("value", "std"))}
        assert keys in ({"value_m", "std_m"}, {"value_rad", "std_rad"}), prm
    assert all(abs(c["r"]) >= 0.5 for c in d["report"]["identification"]["correlations"])
    from elmcal import calibration as C

    for prm in C.report_parameters(C.Calibration.load(cal)):  # what reports show: mm and deg
        keys = {k for k in prm if k.startswith(("value", "std"))}
        assert keys in ({"value_mm", "std_mm"}, {"value_deg", "std_deg"}), prm


def test_identified_parameters_are_determined(ipa_cal):
    """The rank decision (IdentificationOptions.rank_tol = 1e-3) leaves out directions the data cannot
    tell apart: on Series B the identified parameters all have standard errors below a millimetre
    and a degree (with 1e-7, wrist_3/tool combinations came out at 9 +- 3.5e6 deg and +- 25 m)."""
    cal, _, _ = ipa_cal
    d = json.loads(cal.read_text())
    ident = d["report"]["identification"]
    assert ident["condition_number"] < 1000
    for prm in d["kinematics"]["parameters"]:
        if prm["identified"]:
            assert prm.get("std_m", 0) < 1e-3 and prm.get("std_rad", 0) < 0.0175, prm
    from elmcal import core

    o, c = core.IdentificationOptions(), core.CalibrateOptions().identification  # one set of defaults
    assert (o.rank_tol, o.max_iterations, o.outlier_sigmas) == (c.rank_tol, c.max_iterations, c.outlier_sigmas)
    assert o.rank_tol == 1e-3
