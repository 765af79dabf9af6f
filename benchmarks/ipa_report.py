"""The README's IPA UR10 table: within each series (every 4th pose held out) and
across series (calibrate on one, re-register the other on 31 poses spread over it,
evaluate on the rest), mean / p95 / max for nominal, kinematic and the chosen model,
plus what the learned parts would do across set-ups if held at their domain's edge
(policy clamp) instead of being left out (skip, the default).

    .venv/bin/python benchmarks/ipa_report.py [--data ../shared/data/ipa_ur10_landgraf2021] [--json]
"""
import argparse
import json
import os
import time

import numpy as np

import elmcal
from elmcal import calibration as C
from elmcal.data import ipa



def fmt(st):
    return f"{st['mean_mm']:.3f} / {st['p95_mm']:.3f} / {st['max_mm']:.3f}"


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=os.path.join(here, "..", "..", "shared", "data", "ipa_ur10_landgraf2021"))
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    robot = elmcal.load_robot("ur10")
    data = {}
    for s, f in ipa.SERIES.items():
        d = ipa.load(os.path.join(a.data, f))
        data[s] = (d["joints"], d["measured_mm"])
    rows, cals = {}, {}
    t0 = time.perf_counter()
    for s, (Q, P) in data.items():
        test = np.arange(len(Q)) % 4 == 3
        t = time.perf_counter()
        cal, rep = C.calibrate_mm(robot, Q[~test], P[~test], (0, 0, 109))
        t_cal = time.perf_counter() - t
        kin = C.fit_candidate(robot, Q[~test], P[~test], "kinematic", (0, 0, 109))
        nom = C.fit_candidate(robot, Q[~test], P[~test], "nominal", (0, 0, 109))
        rows[f"within {s}"] = {"nominal": C.error_stats(P[test] - C.predict_mm(nom, Q[test])),
                               "kinematic": C.error_stats(P[test] - C.predict_mm(kin, Q[test])),
                               "chosen": C.error_stats(P[test] - C.predict_mm(cal, Q[test])),
                               "chosen_kind": rep["chosen"], "cv": rep["cv"], "n_test": int(test.sum()),
                               "calibrate_s": t_cal, "joint_harmonics": rep.get("joint_harmonics")}
        cals[s] = (cal, kin, nom)
    for src, dst in (("A", "B"), ("B", "A")):
        cal, kin, nom = cals[src]
        Q, P = data[dst]
        fit = np.unique(np.linspace(0, len(Q) - 1, 31).astype(int))
        ev = np.setdiff1d(np.arange(len(Q)), fit)
        r = {}
        for name, c in (("nominal", nom), ("kinematic", kin), ("chosen", cal)):
            r[name] = C.error_stats(P[ev] - C.predict_mm(C.reregistered(c, Q[fit], P[fit]), Q[ev]))
        moved = C.reregistered(cal, Q[fit], P[fit])
        r["chosen, policy clamp"] = C.error_stats(P[ev] - moved.predict(Q[ev], elmcal._core.DomainPolicy.clamp) * 1000)
        r["chosen_kind"] = cal.kind
        r["in_domain_fraction"] = float(np.mean(cal.in_domain(Q[ev])))
        r["n_test"] = int(len(ev))
        rows[f"{src} -> {dst} (re-registered on 31)"] = r
    res = {"rows": rows, "elapsed_s": time.perf_counter() - t0}
    if a.json:
        print(json.dumps(res))
        return
    print("IPA UR10 (Landgraf et al. 2021), error of the measured point [mm], mean / p95 / max")
    print(f"  {'case':<36} {'nominal':>24} {'kinematic':>24} {'chosen':>24}  chosen model")
    for case, r in rows.items():
        print(f"  {case:<36} {fmt(r['nominal']):>24} {fmt(r['kinematic']):>24} {fmt(r['chosen']):>24}  "
              f"{r['chosen_kind']}" + (f" ({r['in_domain_fraction'] * 100:.0f} % of the poses inside its domain)"
                                       if r.get("in_domain_fraction") is not None else "")
              + (f", calibrate {r['calibrate_s']:.1f} s" if "calibrate_s" in r else ""))
        if "chosen, policy clamp" in r:
            print(f"  {'   same, learned parts held at the edge':<36} {'':>24} {'':>24} {fmt(r['chosen, policy clamp']):>24}")
    print(f"  ({res['elapsed_s']:.0f} s)")


if __name__ == "__main__":
    main()
