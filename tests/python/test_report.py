"""`elmcal report` and `calibrate --report` (issue #12): rendered for the IPA Series B calibration and
for a twin, checked as numbers, as a self-contained file, and in a real headless browser."""
import base64
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import elmcal
from elmcal.data import measurements as M
from elmcal import report as R

ROOT = Path(__file__).resolve().parents[2]
#: Screenshots of the browser test are kept here (CI keeps the folder as an artefact).
ARTEFACTS = Path(os.environ.get("ELMCAL_TEST_ARTEFACTS", ROOT / "build" / "test-artefacts"))


def run(*args):
    return subprocess.run([sys.executable, "-m", "elmcal", *map(str, args)], capture_output=True, text=True)


def _check_page(html_path: Path, summary: dict, n_figures: int):
    html = html_path.read_text()
    imgs = re.findall(r'<img src="data:image/png;base64,([A-Za-z0-9+/=]+)"', html)
    assert len(imgs) == n_figures
    for b in imgs:
        assert base64.b64decode(b)[:8] == b"\x89PNG\r\n\x1a\n"
    assert not re.search(r'(src|href)="(https?:|file:|/)', html), "the page must not load anything"
    assert f"{summary['before']['mean_mm']:.3f} mm" in html and f"{summary['after']['mean_mm']:.3f} mm" in html
    assert f"{summary['after']['p95_mm']:.4f}" in html
    return html


@pytest.fixture(scope="module")
def ipa_report(ipa_series, ipa_calibrated, tmp_path_factory):
    """calibrate Series B with --report: the report of the chosen model on B's held-out poses (the
    session's calibration, copied: the tests write beside it)."""
    import shutil

    _, files = ipa_series
    path, p = ipa_calibrated[("B", "cal")]
    d = tmp_path_factory.mktemp("ipa_report")
    shutil.copy(path, d / "calB.json")
    shutil.copytree(Path(path).parent / "reportB", d / "report")
    return d, json.loads(p.stdout), files


def test_report_of_the_ipa_series_b_calibration(ipa_report):
    d, rep, files = ipa_report
    page = d / "report" / "report.html"
    assert Path(rep["report"]).name == "report.html" and Path(rep["report"]).parent.name == "reportB"  # where calibrate wrote it
    figs = sorted(x.name for x in (d / "report").glob("*.png"))
    assert figs == ["domain_coverage.png", "errors_histogram.png", "errors_per_axis.png", "errors_per_pose.png",
                    "errors_workspace.png", "joint_errors.png"]
    # the key numbers are the held-out figures of calibrate, recomputed from the file
    held = rep["holdout"][rep["chosen"]]
    html = page.read_text()
    assert f"{held['mean_mm']:.3f} mm" in html and f"{held['p95_mm']:.4f}" in html
    assert f"{rep['n_holdout']}</div>" in html
    for table in ("cv-table", "holdout-table", "params-table", "unidentified-table", "source-table"):
        assert f'id="{table}"' in html, table
    assert re.search(r'<tr class="chosen"><td class="l">' + re.escape(rep["chosen"]) + r" \(chosen\)", html)
    assert "standard error" in html and "not identifiable from these poses" in html
    assert f"elmcal {elmcal.__version__}" in html and "ur10" in html and str(files["B"]) in html
    # and elmcal report on Series A (another set-up): re-registered, figures for all of it
    p = run("report", d / "calB.json", files["A"], "--reregister", "31", "-o", d / "onA", "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    _check_page(Path(s["html"]), s, len(s["figures"]))
    assert s["after"]["mean_mm"] < s["before"]["mean_mm"]
    assert "registered anew on 31 of its poses" in " ".join(Path(s["html"]).read_text().split())


@pytest.fixture(scope="module")
def twin_report(tmp_path_factory):
    """A UR10 twin calibration and a validation set that repeats five poses ten times (ISO 9283)."""
    from elmcal.control import cell
    from elmcal.twin import Twin

    d = tmp_path_factory.mktemp("twin_report")
    assert run("simulate", "--robot", "ur10", "--poses", "500", "--seed", "1", "-o", d / "id.csv").returncode == 0
    assert run("calibrate", d / "id.csv", "--robot", "ur10", "--quiet", "-o", d / "cal.json").returncode == 0
    c, box, _ = cell.cell_of("ur10", box=None)
    twin = Twin.from_preset("ur10", c.robot, seed=3)
    xyz = cell.sample_targets(40, box, np.random.default_rng(5))
    Q, ok = c.joints_for(xyz)
    Q = np.vstack([Q[ok][:30], np.repeat(Q[ok][30:35], 10, axis=0)])
    M.write(d / "val.csv", joints=Q, measured_mm=c.to_uframe_mm(twin.measure(Q)),
            comments=["measured_frame: tracker"])
    r = R.write(d / "cal.json", d / "val.csv", str(d))
    return d, r


def test_report_of_a_twin_with_repeated_poses(twin_report):
    d, r = twin_report
    html = _check_page(Path(r.html), r.summary, len(r.figures))
    assert r.summary["n"] == 80 and r.summary["after"]["mean_mm"] < 0.5 * r.summary["before"]["mean_mm"]
    assert 'id="iso-table"' in html
    rows = re.findall(r"<tr><td class=\"l\">J\([^<]*\)</td><td>10</td><td>([\d.]+)</td><td>([\d.]+)</td>"
                      r"<td>([\d.]+)</td></tr>", html)
    assert len(rows) == 5
    ap_before, ap_after, rp = (np.array([float(x[k]) for x in rows]) for k in range(3))
    assert (ap_after < ap_before).all() and (rp > 0).all() and (rp < 0.2).all()
    iso = R.iso9283_repeats(np.zeros((4, 6)), np.ones((4, 3)), np.zeros((4, 3)))
    assert iso[0]["AP_before_mm"] == pytest.approx(np.sqrt(3)) and iso[0]["RP_mm"] == 0


def test_report_refuses_bad_input_by_name(twin_report, tmp_path):
    d, _ = twin_report
    p = run("report", d / "cal.json", tmp_path / "nope.csv", "-o", tmp_path / "r")
    assert p.returncode == 2 and "nope.csv" in p.stderr
    p = run("report", d / "cal.json", d / "cal.json", "-o", tmp_path / "r")
    assert p.returncode == 2 and "Traceback" not in p.stderr
    (tmp_path / "afile").write_text("x")
    p = run("report", d / "cal.json", d / "val.csv", "-o", tmp_path / "afile")
    assert p.returncode == 2 and "report folder" in p.stderr and "is a file" in p.stderr
    p = run("calibrate", d / "id.csv", "--robot", "ur10", "-o", tmp_path / "c.json", "--report", tmp_path / "afile")
    assert p.returncode == 2 and "is a file" in p.stderr and not (tmp_path / "c.json").exists()


@pytest.mark.skipif(shutil.which("chromium") is None, reason="chromium not installed (make test installs it)")
def test_report_opens_in_a_headless_browser(twin_report):
    """Chromium loads the page from disk with the network off: every figure decoded (the page's own
    check), the key numbers on it, and a screenshot kept with the test artefacts."""
    d, r = twin_report
    ARTEFACTS.mkdir(parents=True, exist_ok=True)
    shot = ARTEFACTS / "report.png"
    url = Path(r.html).resolve().as_uri()
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run",
             "--proxy-server=127.0.0.1:9", "--virtual-time-budget=5000", "--user-data-dir=" + str(d / "chromium")]
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "ASAN_OPTIONS", "UBSAN_OPTIONS")}
    # (make sanitize preloads the ASan runtime into Python; the browser is not ours to sanitize)
    dom = subprocess.run(["chromium", *flags, "--dump-dom", url], capture_output=True, text=True, timeout=120, env=env)
    assert dom.returncode == 0, dom.stderr[-2000:]
    n = len(r.figures)
    assert f'data-figures-loaded="{n}/{n}"' in dom.stdout
    assert f"{r.summary['after']['mean_mm']:.3f} mm" in dom.stdout
    p = subprocess.run(["chromium", *flags, f"--screenshot={shot}", "--window-size=1100,1600", url],
                       capture_output=True, text=True, timeout=120, env=env)
    assert p.returncode == 0 and shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 20_000


def test_report_of_an_error_model_of_fit(tmp_path):
    """A calibration file of `fit` (user frame, XYZ inputs): no kinematics, no joint curves; the
    domain figure shows the validation points against the model's x, y, z ranges."""
    for args in (["simulate", "--twin", "realistic", "--poses", "150", "--seed", "1", "-o", tmp_path / "id.csv"],
                 ["fit", tmp_path / "id.csv", "--robot", "ns12-185", "-o", tmp_path / "m.json"],
                 ["simulate", "--twin", "realistic", "--poses", "40", "--seed", "2", "-o", tmp_path / "v.csv"]):
        assert run(*args).returncode == 0
    p = run("report", tmp_path / "m.json", tmp_path / "v.csv", "-o", tmp_path / "r", "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    names = sorted(Path(f).name for f in s["figures"])
    assert names == ["domain_coverage.png", "errors_histogram.png", "errors_per_axis.png", "errors_per_pose.png",
                     "errors_workspace.png"]
    html = _check_page(Path(s["html"]), s, 5)
    assert 'id="fig-domain"' in html and 'id="fig-joint_errors"' not in html
    assert s["after"]["mean_mm"] < 0.2 * s["before"]["mean_mm"]
