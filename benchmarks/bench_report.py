"""How long a calibration report takes: gathering the numbers (evaluation, parameters, domain),
the figures (matplotlib) and the page (Jinja2), for a twin validation set and for the IPA
Series A file (11,880 poses) against a Series B calibration.

    .venv/bin/python benchmarks/bench_report.py [--data ../shared/data/ipa_ur10_landgraf2021] [--repeats 3]
"""
import argparse
import os
import subprocess
import sys
import tempfile
import time

from elmcal.data import ipa
from elmcal.data import measurements as M
from elmcal import report as R
from elmcal.report import figures as F


def timed(cal, data_path, out, repeats, reregister=0):
    data = M.read(data_path)
    t = {"gather": [], "figures": [], "page": []}
    for _ in range(repeats):
        t0 = time.perf_counter()
        g = R.gather(cal, data, data_path, reregister)
        t1 = time.perf_counter()
        figs = F.all_figures(g, out)
        t2 = time.perf_counter()
        R.render(g, figs, "bench")
        t3 = time.perf_counter()
        for k, v in zip(t, (t1 - t0, t2 - t1, t3 - t2)):
            t[k].append(v)
    n = len(g["after_mm"])
    best = {k: min(v) for k, v in t.items()}
    print(f"  {os.path.basename(data_path):<28} {n:>6} poses  gather {best['gather']:6.2f} s  figures "
          f"{best['figures']:6.2f} s ({len(figs)})  page {best['page']:6.2f} s  total {sum(best.values()):6.2f} s")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data",
                                                   "ipa_ur10_landgraf2021"))
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    el = [sys.executable, "-m", "elmcal"]
    with tempfile.TemporaryDirectory() as d:
        print(f"calibration report, best of {a.repeats} [s]:")
        for args in (["simulate", "--robot", "ur10", "--poses", "2000", "--seed", "1", "-o", f"{d}/id.csv"],
                     ["simulate", "--robot", "ur10", "--poses", "200", "--seed", "2", "-o", f"{d}/val.csv"],
                     ["calibrate", f"{d}/id.csv", "--robot", "ur10", "--quiet", "-o", f"{d}/cal.json"]):
            subprocess.run(el + args, check=True, capture_output=True)
        timed(f"{d}/cal.json", f"{d}/val.csv", d, a.repeats)
        if os.path.isdir(a.data):
            ipa.convert(os.path.join(a.data, "Series_B/measurements_joint_configurations.csv"), f"{d}/B.csv")
            ipa.convert(os.path.join(a.data, "Series_A/measurements_grid.csv"), f"{d}/A.csv")
            subprocess.run(el + ["calibrate", f"{d}/B.csv", "--robot", "ur10", "--tool-start", "0,0,109", "--quiet",
                                 "-o", f"{d}/calB.json"], check=True, capture_output=True)
            timed(f"{d}/calB.json", f"{d}/A.csv", d, a.repeats, reregister=31)


if __name__ == "__main__":
    main()
