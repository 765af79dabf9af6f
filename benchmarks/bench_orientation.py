"""Several points of a body, a 6-D pose and stated uncertainties (figures, not a test).

First on twins made for each (the tests' UR10 twin, tests/python/test_rigid_body.py): point 1's held-out
error calibrated on 4 markers of one body against point 1 alone, on a 6-D pose against its point alone,
and weighted by stated standard deviations against unweighted. Then a 6-D measurement on real data: IPA Series A and B (a Leica tracker with a
T-Mac probe: position and orientation per pose; B with per-pose standard deviations) calibrated with
the measured orientation ignored, used, and as `calibrate` decides (auto: the kinematic stage's CV),
each evaluated on the other series re-registered on 31 poses: the position error of the point and
the orientation error (the probe's orientation on the tool registered on the same 31 poses).

    .venv/bin/python benchmarks/bench_orientation.py [--twins-only]      (about 3 minutes)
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


def twins():
    """The twins' figures: mean held-out error of point 1 on 300 poses [mm]."""
    sys.path.insert(0, str(ROOT / "tests" / "python"))
    import numpy as np

    import elmcal
    import test_rigid_body as T
    from elmcal import calibration as C
    from elmcal.data import rigid_body as RB
    from elmcal.twin import Twin

    ur10 = elmcal.load_robot("ur10")
    kin = ("nominal", "kinematic")
    print("UR10 twin (0.5-0.8 mm, 0.02-0.08 deg of geometric errors), point 1's held-out error on 300 poses [mm]:")
    for n in (40, 100):
        rng = np.random.default_rng(3)
        real = Twin(ur10, {"geometry": T.GEOMETRY}).real
        Q, Qe = T.configurations(n, rng), T.configurations(300, rng)
        P, _ = T.measure(real, Q, rng, 0.1)
        one = T.held_out_error(C.calibrate_mm(ur10, Q, P[:, 0], kinds=kin)[0], real, Qe, rng)
        four = T.held_out_error(C.calibrate_mm(ur10, Q, P.reshape(n, -1), kinds=kin)[0], real, Qe, rng)
        print(f"  {n:3d} poses, 0.1 mm noise: point 1 alone {one:.4f}, 4 markers of the body {four:.4f}")
    rng = np.random.default_rng(5)
    real = Twin(ur10, {"geometry": T.GEOMETRY}).real
    Q, Qe = T.configurations(80, rng), T.configurations(300, rng)
    P, R = T.measure(real, Q, rng, 0.1, elmcal.rpy_to_matrix(0.3, -0.1, 0.7))
    R = np.array([r @ elmcal.rpy_to_matrix(*rng.normal(0, np.radians(0.002), 3)) for r in R])
    data = {"measured_mm": P[:, 0], "measured_quaternion": T._quaternions(R)}
    six = T.held_out_error(C.calibrate_mm(ur10, Q, RB.fit_inputs(data, True, 0.1, 0.002)["points_mm"], kinds=kin)[0],
                           real, Qe, rng)
    point = T.held_out_error(C.calibrate_mm(ur10, Q, P[:, 0], kinds=kin)[0], real, Qe, rng)
    print(f"   80 poses, 0.1 mm and 0.002 deg: the point alone {point:.4f}, with its orientation {six:.4f}")
    rng = np.random.default_rng(11)
    Q, Qe = T.configurations(80, rng), T.configurations(300, rng)
    std = np.where(np.arange(80) % 2 == 0, 0.02, 0.5)
    P, _ = T.measure(real, Q, rng, 0.0)
    P1 = P[:, 0] + rng.normal(0, 1, (80, 3)) * std[:, None]
    plain = T.held_out_error(C.calibrate_mm(ur10, Q, P1, kinds=kin)[0], real, Qe, rng)
    weighted = T.held_out_error(C.calibrate_mm(ur10, Q, P1, kinds=kin, pose_std_mm=std)[0], real, Qe, rng)
    print(f"   80 poses, half 0.02 mm and half 0.5 mm noise (stated): unweighted {plain:.4f}, weighted {weighted:.4f}")


def main():
    twins()
    if "--twins-only" in sys.argv:
        return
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
