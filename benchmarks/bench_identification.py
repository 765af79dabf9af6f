"""Kinematic identification time (C++ core) for 1,000 and 10,000 poses of the IPA
UR10 Series A (51 parameters before the identifiability check; LM to convergence).

    .venv/bin/python benchmarks/bench_identification.py [--data DIR]
"""
import argparse
import os

import numpy as np

import elmcal
from elmcal import calibration as C
from elmcal.data import ipa


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=os.path.join(here, "..", "..", "shared", "data", "ipa_ur10_landgraf2021"))
    a = ap.parse_args()
    robot = elmcal.load_robot("ur10")
    d = ipa.load(os.path.join(a.data, ipa.SERIES["A"]))
    Q, P = d["joints"], d["measured_mm"]
    print("elmcal kinematic identification benchmark (IPA UR10 Series A)")
    print(f"  {'poses':>6} {'registration [s]':>17} {'identification [s]':>19} {'iterations':>10} {'rank':>5} "
          f"{'RMS before -> after [mm]':>26}")
    for n in (1000, 10000):
        idx = np.linspace(0, len(Q) - 1, n).astype(int)
        reg = C.register(robot, Q[idx], P[idx], (0, 0, 109))
        ident = C.identify(robot, Q[idx], P[idx], reg)
        print(f"  {n:>6} {reg.time_s:17.2f} {ident.time_s:19.2f} {ident.iterations:10d} {ident.rank:5d} "
              f"{ident.rms_start_m * 1000:12.4f} -> {ident.rms_final_m * 1000:.4f}")


if __name__ == "__main__":
    main()
