"""Timing helpers shared by ``elmcal demo`` and ``benchmarks/``: every figure is
median, p99 and worst of repeated measurements, per call."""
from __future__ import annotations

import time

import numpy as np


def stats_us(samples_s) -> dict:
    """median / p99 / worst [us] of per-call times given in seconds."""
    a = np.asarray(samples_s, dtype=float) * 1e6
    return {"median_us": float(np.median(a)), "p99_us": float(np.percentile(a, 99)),
            "worst_us": float(a.max()), "n": int(a.size)}


def time_calls(fn, args_list, warmup: int = 100) -> dict:
    """Time fn(*args) once per element of args_list (after a warm-up)."""
    for a in args_list[:warmup]:
        fn(*a)
    out = np.empty(len(args_list))
    clock = time.perf_counter
    for i, a in enumerate(args_list):
        t0 = clock()
        fn(*a)
        out[i] = clock() - t0
    return stats_us(out)


def time_batch(fn, arg, n_items: int, repeats: int = 20) -> dict:
    """Time a vectorised call fn(arg) over n_items; per-item figures over repeats."""
    fn(arg)
    out = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        fn(arg)
        out[i] = (time.perf_counter() - t0) / n_items
    return stats_us(out)


def random_joints(robot, n: int, seed: int = 1) -> np.ndarray:
    """n joint vectors uniform within the limits (wrist joints within +-180 deg)."""
    rng = np.random.default_rng(seed)
    lo = np.maximum(robot.lower_limits, -np.pi)
    hi = np.minimum(robot.upper_limits, np.pi)
    return rng.uniform(lo, hi, size=(n, robot.dof))


def kinematics_timings(robot, n_single: int = 2000, n_batch: int = 10000, n_kdl: int = 300,
                       seed: int = 1) -> dict:
    """FK, analytic IK and KDL IK timed through Python (single calls and vectorised)."""
    from elmcal import AnalyticIK, NumericIK

    ik = AnalyticIK(robot)
    nik = NumericIK(robot)
    Q = random_joints(robot, max(n_single, n_batch), seed)
    T = robot.fk(Q)
    cfgs = [ik.config_of(q) for q in Q[:n_single]]
    res = {
        "fk_single": time_calls(robot.fk, [(q,) for q in Q[:n_single]]),
        "fk_batch": time_batch(robot.fk, Q[:n_batch], n_batch),
        "ik_analytic_single": time_calls(ik.solve, [(t, c) for t, c in zip(T[:n_single], cfgs)]),
        "ik_analytic_batch": time_batch(lambda t: ik.solve(t, "W"), T[:n_batch], n_batch),
        "ik_kdl_single": time_calls(nik.solve, [(t, q + 0.2) for t, q in zip(T[:n_kdl], Q[:n_kdl])],
                                    warmup=10),
    }
    return res


def format_table(rows: dict, title: str) -> str:
    lines = [title, f"  {'call':<22} {'median [us]':>12} {'p99 [us]':>10} {'worst [us]':>11} {'n':>7}"]
    for k, v in rows.items():
        lines.append(f"  {k:<22} {v['median_us']:12.3f} {v['p99_us']:10.3f} {v['worst_us']:11.1f} {v['n']:7d}")
    return "\n".join(lines)
