"""The C++ controller loop (elmcal-controller), run as a user would."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("ELMCAL_CONTROLLER", ROOT / "build/cpp/cpp/tools/elmcal-controller"))
pytestmark = pytest.mark.skipif(not BIN.exists(), reason=f"{BIN} not built (make cpp builds it)")


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    d = tmp_path_factory.mktemp("ctl")
    run = lambda *a: subprocess.run([sys.executable, "-m", "elmcal", *a], capture_output=True, text=True, check=True)
    run("simulate", "--twin", "thesis", "--poses", "400", "-o", str(d / "id.csv"))
    run("fit", str(d / "id.csv"), "-o", str(d / "m.json"), "--robot", "ns12-185")
    lines = ["x_mm,y_mm,z_mm", "# a comment", "1000,-100,800", "1200,150,700,0,90,0", "1100,oops,900",
             "1000,0", "900,-300,1100", "5000,0,500"]
    (d / "targets.csv").write_text("\n".join(lines) + "\n")
    return d


def ctl(*a):
    return subprocess.run([str(BIN), *a], capture_output=True, text=True)


def test_loop_json_stats_bad_lines_and_twin(model):
    out = model / "cmds.csv"
    p = ctl("--robot", "ns12-185", "--model", str(model / "m.json"), "--targets", str(model / "targets.csv"),
            "--cycle-ms", "0.4", "--twin", "thesis", "--output", str(out), "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert set(s) >= {"cycles", "compensation_us", "cycle_us", "deadline_misses", "status"}
    assert set(s["compensation_us"]) == set(s["cycle_us"]) == {"p50", "p99", "max"}
    # the whole cycle holds the compensation (and the rings around it)
    assert s["cycle_us"]["p50"] >= s["compensation_us"]["p50"] and s["cycle_us"]["max"] >= s["compensation_us"]["max"]
    assert s["cycles"] == 4
    assert s["status"]["bad_line"] == 2 and s["status"]["ok"] == 3 and s["status"]["unreachable"] == 1
    assert "line 5 skipped: 'oops' is not a number" in p.stderr
    assert "line 6 skipped: 2 values" in p.stderr
    assert s["error_mm"]["after"]["mean"] * 20 < s["error_mm"]["before"]["mean"]
    rows = out.read_text().splitlines()
    assert rows[0] == "pose,status,j1_deg,j2_deg,j3_deg,j4_deg,j5_deg,j6_deg,x_mm,y_mm,z_mm,e1_deg,e2_deg,e3_deg," \
                      "iterations,calc_us,outside" and len(rows) == 5
    assert rows[1].split(",")[:2] == ["1", "ok"]  # the first data line; bad lines keep their number
    assert [r.split(",")[0] for r in rows[1:]] == ["1", "2", "5", "6"]


def test_stdin_and_fast_mode(model):
    p = subprocess.run([str(BIN), "--robot", "ns12-185", "--model", str(model / "m.json"), "--fast"],
                       input="1000,-100,800\n1050,-100,800\n", capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert p.stdout.splitlines()[0].startswith("pose,status") and len(p.stdout.splitlines()) == 3
    assert "2 cycles (as fast as possible)" in p.stderr


def test_bad_set_up_is_named(model):
    assert "cannot open calibration file" in ctl("--robot", "ns12-185", "--model", "/nope.json").stderr
    p = ctl("--robot", "ns12-185", "--model", str(model / "m.json"), "--cycle-ms", "0.1")
    assert p.returncode == 2 and "at least 0.4" in p.stderr
    p = ctl("--urdf", "/nope.urdf", "--model", str(model / "m.json"))
    assert p.returncode == 2 and "cannot open URDF file '/nope.urdf'" in p.stderr
    p = ctl("--robot", "ns12-185", "--model", str(model / "m.json"), "--bogus")
    assert p.returncode == 2 and "unknown option '--bogus'" in p.stderr


def test_strict_numbers_and_no_output_without_targets(model, tmp_path):
    # was: 0x4b0 read as 1200, junk after a NUL and trailing commas accepted, a first line with a
    # letter taken for a header (refusing the run), and a file of bad lines replacing --output
    t = tmp_path / "t.csv"
    t.write_bytes(b"abc,1,2\n0x4b0,0,800\n1200,0,800,\n1100,inf,800\n1200,0,800\x00junk\n1000,-100,800\n")
    out = tmp_path / "c.csv"
    p = ctl("--robot", "ns12-185", "--model", str(model / "m.json"), "--targets", str(t), "--fast",
            "--output", str(out), "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["status"] == {"bad_line": 5, "ok": 1}
    for msg in ("line 1 skipped: 'abc' is not a number", "'0x4b0' is not a number",
                "line 3 skipped: empty field", "'inf' is not a number", "a NUL byte in the line"):
        assert msg in p.stderr, msg
    keep = tmp_path / "keep.csv"
    keep.write_text("keep me\n")
    (tmp_path / "bad.csv").write_text("oops\nbad\n")
    p = ctl("--robot", "ns12-185", "--model", str(model / "m.json"), "--targets", str(tmp_path / "bad.csv"),
            "--output", str(keep))
    assert p.returncode == 2 and "no valid target" in p.stderr and keep.read_text() == "keep me\n"


def test_values_beyond_their_physical_range_are_bad_lines(model, tmp_path):
    # found by the fuzz driver (tests/fuzz): a joint seed of -1.8e308 deg overflowed to -inf rad
    # on its way to SI and reached the loop as a "target"
    t = tmp_path / "t.csv"
    t.write_text("id,x_mm,y_mm,z_mm,j1_deg,j2_deg,j3_deg,j4_deg,j5_deg,j6_deg\n"
                 "1,1200,0,800,0,0,-90,-1.7976931348623157e308,-90,0\n"
                 "2,2e6,0,800,0,0,-90,0,-90,0\n"
                 "3,1200,0,800,0,0,-90,0,-90,0\n")
    p = ctl("--robot", "ns12-185", "--model", str(model / "m.json"), "--targets", str(t), "--fast",
            "--output", str(tmp_path / "c.csv"), "--json")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["status"]["bad_line"] == 2
    assert "line 2 skipped: angle [deg] -1.79769e+308 is outside +-100000" in p.stderr
    assert "line 3 skipped: position [mm] 2e+06 is outside +-1e+06" in p.stderr


def test_the_controller_streams_its_targets(model):
    """The first command comes out while the input is still open (a controller streams: memory does
    not grow with the number of targets), and a header naming a column twice is refused."""
    import queue
    import threading

    p = subprocess.Popen([str(BIN), "--robot", "ns12-185", "--model", str(model / "m.json"), "--cycle-ms", "1"],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, bufsize=1)
    lines = queue.Queue()
    reader = threading.Thread(target=lambda: [lines.put(ln) for ln in p.stdout], daemon=True)
    reader.start()
    try:
        p.stdin.write("x_mm,y_mm,z_mm\n1000,-100,800\n")
        p.stdin.flush()
        header, first = lines.get(timeout=20), lines.get(timeout=20)  # the header and the first command
        assert header.startswith("pose,status,") and first.startswith("1,ok,"), (header, first)
        assert p.poll() is None  # still waiting for more targets
        p.stdin.write("1050,-100,800\n")
        p.stdin.close()
        assert p.wait(timeout=20) == 0
        reader.join(timeout=10)
        assert lines.get(timeout=1).startswith("2,ok,")
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        reader.join(timeout=10)
        p.stdout.close()
        p.stderr.close()
    c = subprocess.run([str(BIN), "--robot", "ns12-185", "--model", str(model / "m.json"), "--fast"],
                       input="x_mm,x_mm,y_mm,z_mm\n1,2,3,4\n", capture_output=True, text=True)
    assert c.returncode == 2 and "names column 'x_mm' twice" in c.stderr, c.stderr


def _many_targets(path, n=4000):
    import numpy as np

    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.uniform(900, 1300, n), rng.uniform(-300, 300, n), rng.uniform(600, 1100, n)])
    path.write_text("x_mm,y_mm,z_mm\n" + "".join(f"{x:.3f},{y:.3f},{z:.3f}\n" for x, y, z in pts))


@pytest.mark.parametrize("sig,code", [("SIGINT", 130), ("SIGTERM", 143)])
def test_a_signal_ends_the_loop_and_leaves_no_partial_file(model, tmp_path, sig, code):
    import signal
    import time

    _many_targets(tmp_path / "t.csv")
    (tmp_path / "out.csv").write_text("the last run's commands\n")
    p = subprocess.Popen([str(BIN), "--robot", "ns12-185", "--model", str(model / "m.json"), "--targets",
                          str(tmp_path / "t.csv"), "--cycle-ms", "2", "--output", str(tmp_path / "out.csv")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(1.5)  # a 2 ms cycle: 8 s for the targets, the loop is running
    p.send_signal(getattr(signal, sig))
    out, err = p.communicate(timeout=30)
    assert p.returncode == code and "interrupted" in err, (p.returncode, err[-300:])
    assert sorted(x.name for x in tmp_path.iterdir()) == ["out.csv", "t.csv"]  # no temporary file left
    assert (tmp_path / "out.csv").read_text() == "the last run's commands\n"  # the last complete file kept


def test_a_file_size_limit_is_named_and_leaves_nothing(model, tmp_path):
    import resource

    _many_targets(tmp_path / "t.csv", 3000)
    limit = lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))
    p = subprocess.run([str(BIN), "--robot", "ns12-185", "--model", str(model / "m.json"), "--targets",
                        str(tmp_path / "t.csv"), "--fast", "--output", str(tmp_path / "out.csv")],
                       capture_output=True, text=True, preexec_fn=limit)
    assert p.returncode == 2 and "File too large" in p.stderr and "commands file" in p.stderr, p.stderr[-300:]
    assert sorted(x.name for x in tmp_path.iterdir()) == ["t.csv"]


@pytest.mark.parametrize("junk", ["\x1b[31mred", "\x07bell", "x" * 500, "\x7f\x01"])
def test_what_the_controller_echoes_is_escaped_and_bounded(model, tmp_path, junk):
    lines = ["x_mm,y_mm,z_mm"] + [f"1000,{junk},800"] * 100 + ["1000,-100,800"]
    (tmp_path / "t.csv").write_text("\n".join(lines) + "\n")
    p = ctl("--robot", "ns12-185", "--model", str(model / "m.json"), "--targets", str(tmp_path / "t.csv"), "--fast",
            "--output", str(tmp_path / "out.csv"))
    assert p.returncode == 0, p.stderr
    assert not any(ord(c) < 32 and c != "\n" or ord(c) == 127 for c in p.stderr), repr(p.stderr[:200])
    skipped = [ln for ln in p.stderr.splitlines() if "skipped:" in ln]
    assert len(skipped) == 20 and "and 80 more line(s) skipped (100 in all)" in p.stderr
    assert max(len(ln) for ln in skipped) < 160
