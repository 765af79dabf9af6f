"""Measurement planning benchmark (issue 20): does a planned set of N poses calibrate as well as
twice as many random ones?

On the IPA UR10 data (Landgraf et al., IEEE CASE 2021), Series A's 11,910 measured poses are the
pool. For N = 50, 100, 200: `elmcal plan` chooses N of them (joints only); the calibration
(elmcal calibrate, all candidates, chosen by CV) is made from the measurements of just those poses
and evaluated on the rest of A (its own registration) and on Series B (re-registered on 31 poses,
another set-up). The same for random choices of N and of 2N poses (mean of --draws draws).
Then the prediction: plan's expected error on new poses, with its default assumption (the planned
poses are those of the default), against the RMS the calibration reaches on the rest of A, and with
--reregister 31 (the registration's own error added) against B's; and with the noise taken as the per-coordinate residual of a kinematic calibration of Series B
(the level a UR10's kinematic model leaves), against what the kinematic stage of the planned
calibration reaches on the rest of A.
Last, the time to plan 100 of the pool's poses. Mean error of the measured point [mm].

    .venv/bin/python benchmarks/bench_planning.py [--data ../shared/data/ipa_ur10_landgraf2021] [--draws 10]
"""
import argparse
import json
import os
import time

import numpy as np

import elmcal
from elmcal import calibration as C
from elmcal import core
from elmcal.data import ipa
from elmcal.control import planning
from elmcal.control.cell import Cell

TOOL = (0.0, 0.0, 109.0)


def mean_mm(E):
    return float(np.linalg.norm(E, axis=1).mean())


def rms_mm(E):
    return float(np.sqrt((np.linalg.norm(E, axis=1) ** 2).mean()))


def rereg(cal, Q, P, n=31, stat=mean_mm):
    fit = np.unique(np.linspace(0, len(Q) - 1, n).astype(int))
    ev = np.setdiff1d(np.arange(len(Q)), fit)
    return stat(P[ev] - C.predict_mm(C.reregistered(cal, Q[fit], P[fit]), Q[ev]))


def scores(robot, QA, PA, QB, PB, idx):
    """Calibrate on A's poses idx; mean error on the rest of A and on B (re-registered)."""
    rest = np.setdiff1d(np.arange(len(QA)), idx)
    cal, rep = C.calibrate_mm(robot, QA[idx], PA[idx], TOOL)
    E = PA[rest] - C.predict_mm(cal, QA[rest])
    return {"A_rest": mean_mm(E), "B": rereg(cal, QB, PB), "A_rest_rms": rms_mm(E), "B_rms": rereg(cal, QB, PB, stat=rms_mm),
            "chosen": rep["chosen"]}


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=os.path.join(here, "..", "..", "shared", "data", "ipa_ur10_landgraf2021"))
    ap.add_argument("--draws", type=int, default=10)
    ap.add_argument("--sizes", default="50,100,200")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    robot = elmcal.load_robot("ur10")
    cell = Cell(robot, (0, 0, 0, 0, 0, 0), "", (0, 180, 0))
    data = {}
    for s, f in ipa.SERIES.items():
        d = ipa.load(os.path.join(a.data, f))
        data[s] = (d["joints"], d["measured_mm"])
    (QA, PA), (QB, PB) = data["A"], data["B"]
    # the noise level for the prediction: what a kinematic calibration of the other set-up leaves
    kinB = C.fit_candidate(robot, QB, PB, "kinematic", TOOL)
    sigma_mm = rms_mm(PB - C.predict_mm(kinB, QB)) / np.sqrt(3)
    rng = np.random.default_rng(0)
    rows = []
    for N in (int(x) for x in a.sizes.split(",")):
        t = time.perf_counter()
        o = core.PlanOptions(poses=N)  # the default assumption, as `plan` runs (with --reregister 31 for B)
        o.reregister_poses = 31
        r = planning.plan(cell, QA, TOOL, o)
        plan_s = time.perf_counter() - t
        sel = np.asarray(r.selected, int)
        predicted_default = r.predicted_measured_rms_m * 1e3
        predicted_default_b = r.predicted_reregistered_rms_m * 1e3
        r = planning.plan(cell, QA, TOOL, core.PlanOptions(poses=N, noise_m=sigma_mm / 1e3))  # B's level: its prediction
        planned = scores(robot, QA, PA, QB, PB, sel)
        kin = C.fit_candidate(robot, QA[sel], PA[sel], "kinematic", TOOL)
        rest = np.setdiff1d(np.arange(len(QA)), sel)
        reached_kin = rms_mm(PA[rest] - C.predict_mm(kin, QA[rest]))
        rand = {}
        for k in (1, 2):
            draws = [scores(robot, QA, PA, QB, PB, rng.choice(len(QA), k * N, replace=False)) for _ in range(a.draws)]
            rand[k] = {key: float(np.mean([d[key] for d in draws])) for key in ("A_rest", "B")}
            rand[k]["sd_A_rest"] = float(np.std([d["A_rest"] for d in draws]))
        rows.append({"N": N, "plan_s": plan_s, "planned": planned, "random_N": rand[1], "random_2N": rand[2],
                     "predicted_measured_rms_mm": r.predicted_measured_rms_m * 1e3,
                     "predicted_default_rms_mm": predicted_default,
                     "predicted_default_reregistered_rms_mm": predicted_default_b,
                     "kinematic_reached_rms_mm": reached_kin,
                     "observability_index": r.observability_index, "condition_number": r.condition_number})
        if not a.json:
            p, r1, r2 = planned, rand[1], rand[2]
            print(f"N={N:4d} plan {plan_s:5.2f} s | rest of A: planned {p['A_rest']:.4f}  random N {r1['A_rest']:.4f} "
                  f"(sd {r1['sd_A_rest']:.4f})  random 2N {r2['A_rest']:.4f} | B: planned {p['B']:.4f}  random N "
                  f"{r1['B']:.4f}  random 2N {r2['B']:.4f} | chosen {p['chosen']} | predicted {rows[-1]['predicted_measured_rms_mm']:.4f}"
                  f" vs kinematic reached {reached_kin:.4f} mm rms | default assumption: expected {predicted_default:.3f}, "
                  f"reached (RMS) rest of A {p['A_rest_rms']:.3f} ({100 * (1 - predicted_default / p['A_rest_rms']):.1f} % "
                  f"low); re-registered on 31: expected {predicted_default_b:.3f}, reached B {p['B_rms']:.3f} "
                  f"({100 * (1 - predicted_default_b / p['B_rms']):.1f} % low)", flush=True)
    t = time.perf_counter()
    planning.plan(cell, QA, TOOL, core.PlanOptions(poses=100))
    t100 = time.perf_counter() - t
    res = {"rows": rows, "noise_mm": sigma_mm, "plan_100_of_pool_s": t100, "pool": int(len(QA)), "draws": a.draws}
    if a.json:
        print(json.dumps(res))
        return
    print(f"noise for the prediction: {sigma_mm:.4f} mm per coordinate (kinematic residual of Series B)")
    print(f"plan 100 of {len(QA)} candidate poses: {t100:.2f} s")


if __name__ == "__main__":
    main()
