"""A 6-D measurement on real data (figures, not a test): IPA Series A and B (a Leica tracker with a
T-Mac probe: position and orientation per pose; B with per-pose standard deviations) calibrated with
the measured orientation ignored, used, and as `calibrate` decides (auto: the kinematic stage's CV),
each evaluated on the other series re-registered on 31 poses: the position error of the point and
the orientation error (the probe's orientation on the tool registered on the same 31 poses).

    .venv/bin/python benchmarks/bench_orientation.py      (about 3 minutes)
"""
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "ipa_ur10_landgraf2021"
SERIES = {"A": "Series_A/measurements_grid.csv", "B": "Series_B/measurements_joint_configurations.csv"}


def elmcal(*args):
    r = subprocess.run([sys.executable, "-m", "elmcal", *map(str, args)], capture_output=True, text=True)
    if r.returncode:
        raise SystemExit(r.stderr)
    return r.stdout


def main():
    if not (DATA / SERIES["A"]).exists():
        raise SystemExit(f"the IPA data set is not at {DATA}")
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        for s, f in SERIES.items():
            elmcal("convert", "--from", "ipa", DATA / f, "-o", d / f"{s}.csv")
        print("IPA UR10: calibrate on one series (every 4th pose held out), evaluate on the other (--reregister 31):")
        print(f"  {'on':>2} {'orientation':>11} {'used':>5} {'chosen':>24} {'held out [mm]':>14} {'other series [mm]':>18}"
              f" {'orientation [deg]':>18} {'kin. CV with/without [mm]':>26} {'time [s]':>9}")
        for s, other in (("A", "B"), ("B", "A")):
            for how in ("ignore", "use", "auto"):
                t = time.time()
                rep = json.loads(elmcal("calibrate", d / f"{s}.csv", "--robot", "ur10", "-o", d / "c.json", "--json",
                                        "--quiet", "--measured-orientation", how))
                dt = time.time() - t
                ev = json.loads(elmcal("evaluate", d / "c.json", d / f"{other}.csv", "--reregister", 31, "--json"))
                o = rep.get("orientation", {})
                cv = (f"{o['kinematic_cv_with_mm']:.4f}/{o['kinematic_cv_without_mm']:.4f}"
                      if "kinematic_cv_with_mm" in o else "")
                print(f"  {s:>2} {how:>11} {str(o.get('used', False)):>5} {rep['chosen']:>24} "
                      f"{rep['holdout'][rep['chosen']]['mean_mm']:14.4f} {ev['after']['mean_mm']:18.4f} "
                      f"{ev['orientation']['mean_deg']:18.4f} {cv:>26} {dt:9.1f}")


if __name__ == "__main__":
    main()
