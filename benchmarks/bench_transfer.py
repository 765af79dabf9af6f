"""Transfer benchmark (issue 16, "do no harm"): is a calibration still right outside its own data?

On the IPA UR10 data (Landgraf et al., IEEE CASE 2021): calibrate on Series A and on Series B (every
4th pose held out), then evaluate
  - within each series on its held-out poses;
  - across set-ups, A -> B and B -> A, re-registered on 31 poses spread over the other series;
  - blocked splits within each series: calibrate on one half of joint 1's range, of the workspace
    (along the principal axis of the measured points), of the gravity load on the forearm (joint 2 +
    joint 3) and on the wrist (joints 2 + 3 + 4), and evaluate on the other half with the
    calibration's own registration;
every candidate fitted on its own (fit_candidate) plus the one calibrate chooses, and the nominal.
Mean error of the measured point [mm]; "worse" marks a chosen model worse than the kinematic stage.
Also the time calibrate spends per candidate on Series A (CPU seconds over its folds).

    .venv/bin/python benchmarks/bench_transfer.py [--data ../shared/data/ipa_ur10_landgraf2021] [--json]
    .venv/bin/python benchmarks/bench_transfer.py --sweep-k   # A -> B and B -> A with K forced
"""
import argparse
import json
import os
import time

import numpy as np

import elmcal
from elmcal import calibration as C
from elmcal.data import ipa

TOOL = (0, 0, 109)
KINDS = tuple(C.CANDIDATES)  # every candidate


def mean_mm(E):
    return float(np.linalg.norm(E, axis=1).mean())


def rereg(cal, Q, P, n=31):
    fit = np.unique(np.linspace(0, len(Q) - 1, n).astype(int))
    ev = np.setdiff1d(np.arange(len(Q)), fit)
    return mean_mm(P[ev] - C.predict_mm(C.reregistered(cal, Q[fit], P[fit]), Q[ev]))


def models(robot, Q, P):
    """The chosen calibration and each candidate of KINDS fitted on its own."""
    t = time.perf_counter()
    cal, rep = C.calibrate_mm(robot, Q, P)  # no tool start: the registration finds it
    dt = time.perf_counter() - t
    out = {k: C.fit_candidate(robot, Q, P, k, TOOL) for k in KINDS}
    out["chosen"] = cal
    return out, rep, dt


def row(ms, err):
    r = {k: err(c) for k, c in ms.items()}
    r["worse"] = r["chosen"] > r["kinematic"] * 1.001
    return r


def sweep_k(robot, data):
    """A -> B and B -> A (re-registered on 31) with the harmonic count forced to each K of the grid,
    candidates kinematic and joint_harmonics(+compliance), as test_extrapolation's sweep (half of A)."""
    from elmcal import core

    grid = list(core.JointErrorOptions().harmonics_grid)
    print("Harmonic count forced: mean error [mm] on the other set-up, re-registered on 31 poses")
    print(f"  {'case':<40}{'kinematic':>10}" + "".join(f"{'K=' + str(K):>8}" for K in grid))
    for src, dst in (("A", "B"), ("B", "A")):
        Q, P = data[src]
        if src == "A":
            Q, P = Q[::2], P[::2]
        Qd, Pd = data[dst]
        kin = rereg(C.fit_candidate(robot, Q, P, "kinematic", TOOL), Qd, Pd)
        for kind in ("joint_harmonics", "joint_harmonics+compliance"):
            errs = []
            for K in grid:
                o = C.options(("kinematic", kind), tool_start_mm=TOOL, harmonics_grid=[K])
                errs.append(rereg(core.calibrate(robot, Q, P / 1000.0, o).calibration, Qd, Pd))
            name = f"{src}{' (half)' if src == 'A' else ''} -> {dst}, {kind}"
            print(f"  {name:<40}{kin:10.3f}" + "".join(f"{e:8.3f}" for e in errs)
                  + ("  WORSE than kinematic" if max(errs) > kin * 1.001 else ""))


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=os.path.join(here, "..", "..", "shared", "data", "ipa_ur10_landgraf2021"))
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--sweep-k", action="store_true", help="only the harmonic-count sweep across set-ups")
    a = ap.parse_args()
    robot = elmcal.load_robot("ur10")
    data = {}
    for s, f in ipa.SERIES.items():
        d = ipa.load(os.path.join(a.data, f))
        data[s] = (d["joints"], d["measured_mm"])
    if a.sweep_k:
        sweep_k(robot, data)
        return
    t0 = time.perf_counter()
    rows, chosen, cal_time, fitted, per_candidate = {}, {}, {}, {}, {}
    for s, (Q, P) in data.items():
        test = np.arange(len(Q)) % 4 == 3
        ms, rep, dt = models(robot, Q[~test], P[~test])
        fitted[s], cal_time[s] = ms, dt
        per_candidate[s] = {k: v["time_s"] for k, v in rep["cv"].items()}
        rows[f"within {s} (held-out every 4th)"] = row(ms, lambda c: mean_mm(P[test] - C.predict_mm(c, Q[test])))
        chosen[f"within {s} (held-out every 4th)"] = rep["chosen"]
    for src, dst in (("A", "B"), ("B", "A")):
        Qd, Pd = data[dst]
        key = f"{src} -> {dst} (re-registered on 31)"
        rows[key] = row(fitted[src], lambda c: rereg(c, Qd, Pd))
        chosen[key] = chosen[f"within {src} (held-out every 4th)"]
    for s, (Q, P) in data.items():
        Pc = P - P.mean(axis=0)
        axis = np.linalg.eigh(Pc.T @ Pc)[1][:, -1]
        for what, key in (("joint 1", Q[:, 0]), ("workspace", Pc @ axis), ("gravity on joints 2+3", Q[:, 1] + Q[:, 2]),
                          ("gravity on joints 2+3+4", Q[:, 1] + Q[:, 2] + Q[:, 3])):
            for half in ("lower", "upper"):
                train = key < np.median(key) if half == "lower" else key >= np.median(key)
                ms, rep, _ = models(robot, Q[train], P[train])
                name = f"{s}: {what} {half} half -> other half"
                rows[name] = row(ms, lambda c: mean_mm(P[~train] - C.predict_mm(c, Q[~train])))
                chosen[name] = rep["chosen"]
    res = {"rows": rows, "chosen": chosen, "calibrate_s": cal_time, "candidate_cpu_s": per_candidate,
           "elapsed_s": time.perf_counter() - t0}
    if a.json:
        print(json.dumps(res))
        return
    cols = list(KINDS) + ["chosen"]
    short = {"joint_harmonics": "harm", "joint_harmonics+compliance": "harm+comp", "joint_harmonics+learned": "harm+lrn",
             "compliance": "comp", "kinematic": "kin", "nominal": "nom", "hybrid_xyz": "hyb_xyz"}
    print("IPA UR10 (Landgraf et al. 2021): mean error of the measured point [mm]")
    print(f"  {'case':<48}" + "".join(f"{short.get(c, c):>10}" for c in cols) + "  chosen model")
    for case, r in rows.items():
        print(f"  {case:<48}" + "".join(f"{r[c]:10.3f}" for c in cols) + f"  {chosen[case]}"
              + ("  WORSE than kinematic" if r["worse"] else ""))
    print(f"  calibrate (all candidates, wall): A {cal_time['A']:.1f} s, B {cal_time['B']:.1f} s; total {res['elapsed_s']:.0f} s")
    for s, t in per_candidate.items():
        print(f"  Series {s}, CPU per candidate over its folds [s]: " + ", ".join(f"{k} {v:.2f}" for k, v in t.items()))


if __name__ == "__main__":
    main()
