"""The thesis's COMAU NS 12-1.85 set-up: Appendix A joint/position pairs and
their reproduction by elmcal's kinematics."""
from __future__ import annotations

import csv
import time
from importlib import resources

import numpy as np

from elmcal import AnalyticIK, IkStatus, load_robot
from elmcal.control import comau
from elmcal.progress import notify

ROBOT = "ns12-185"


def appendix_a() -> list[dict]:
    """Rows of the thesis's Appendix A (``data/thesis/appendix_a.csv``, installed as package data):
    point, joints [deg], POS [mm, deg], cnfg."""
    text = (resources.files("elmcal") / "thesis" / "appendix_a.csv").read_text()
    lines = [ln for ln in text.splitlines() if ln and not ln.startswith("#")]
    rows = []
    for r in csv.DictReader(lines):
        rows.append({
            "point": int(r["point"]),
            "joints_deg": np.array([float(r[f"j{i}_deg"]) for i in range(1, 7)]),
            "pos": np.array([float(r[k]) for k in ("x_mm", "y_mm", "z_mm", "e1_deg", "e2_deg", "e3_deg")]),
            "cnfg": r["cnfg"],
        })
    return rows


def appendix_a_check(robot=None) -> list[dict]:
    """FK of the printed joints in the 30 deg user frame, and IK of the printed POS.

    Returns per point: the FK position error [mm], the FK orientation error [deg]
    against (0, 90, 0), and the largest IK joint difference [deg]."""
    robot = robot or load_robot(ROBOT)
    ik = AnalyticIK(robot)
    fr = comau.frames(uframe=comau.THESIS_UFRAME)
    out = []
    for row in appendix_a():
        q = np.radians(row["joints_deg"])
        T_uf = fr.uframe_tcp(robot.fk(q))
        target = comau.pos_to_transform(*row["pos"])
        dp = (T_uf[:3, 3] - target[:3, 3]) * 1000.0
        R = T_uf[:3, :3].T @ target[:3, :3]
        drot = np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))
        q_ik, status = ik.solve(fr.uframe @ target, row["cnfg"])
        dq = np.abs(np.degrees(q_ik) - row["joints_deg"]).max() if status == IkStatus.ok else np.nan
        out.append({"point": row["point"], "fk_pos": comau.transform_to_pos(T_uf),
                    "fk_error_mm": float(np.linalg.norm(dp)), "fk_rot_error_deg": float(drot),
                    "ik_status": status, "ik_max_joint_error_deg": float(dq),
                    "cnfg_fk": comau.format_cnfg(ik.config_of(q)), "row": row})
    return out


# ---------------------------------------------------------------------------
# The thesis study: dataset, the four simulations, and the models it should have used.

#: Figures printed in the thesis (RMSE [mm], train / test). The ΔZ test figure is
#: printed as 0.1138, a copy of ΔY's, so it is not a result.
THESIS_TABLE = {"dx": (0.3060, 0.3095), "dy": (0.1085, 0.1138), "dz": (0.0296, None), "abs": (0.0117, 0.0118)}
N_POSES, N_TRAIN = 1000, 800


def thesis_positions(seed: int) -> np.ndarray:
    """Commanded positions [mm] as the thesis's MATLAB builds them: each axis indexes
    the first 1000 entries of its value list with randperm(1000), so the box really is
    X 800..1400 (with 800..1198 twice), Y -600..399, Z 312..1311."""
    rng = np.random.default_rng(seed)
    xs = np.concatenate([np.arange(800, 1401), np.arange(800, 1401)])
    ys = np.arange(-600, 601)
    zs = np.arange(312, 1688)
    return np.column_stack([xs[rng.permutation(N_POSES)], ys[rng.permutation(N_POSES)],
                            zs[rng.permutation(N_POSES)]]).astype(float)


def make_dataset(seed: int, robot=None, perturbation=None) -> dict:
    """Commanded poses POS(x, y, z, 0, 90, 0, 'W') in the 30 deg user frame, IK on the
    nominal robot, FK on the perturbed twin. Unreachable poses are reported and dropped.

    Returns xyz_mm (commanded, user frame), q (rad), measured_mm, error_mm
    (e = measured - commanded), n_unreachable."""
    from elmcal import GeometricPerturbation

    robot = robot or load_robot(ROBOT)
    real = robot.perturbed(perturbation or GeometricPerturbation.thesis())
    ik = AnalyticIK(robot)
    uf = comau.pos_to_transform(*comau.THESIS_UFRAME)
    P = thesis_positions(seed)
    T = np.repeat(comau.pos_to_transform(0, 0, 0, 0, 90, 0)[None], len(P), axis=0)
    T[:, :3, 3] = P / 1000.0
    Q, status = ik.solve(uf @ T, "W")
    ok = status == int(IkStatus.ok)
    P, Q = P[ok], Q[ok]
    measured = (np.linalg.inv(uf) @ real.fk(Q))[:, :3, 3] * 1000.0
    return {"xyz_mm": P, "q": Q, "measured_mm": measured, "error_mm": measured - P,
            "n_unreachable": int((~ok).sum()), "seed": seed}


def _vec_rmse(E):
    E = np.asarray(E, float).reshape(len(E), -1)
    return float(np.sqrt(np.mean(np.sum(E ** 2, axis=1))))


def _simulation_specs():
    """(key, description, inputs(ds) [m or rad], targets(ds) [mm], estimator kwargs)."""
    thesis_kw = dict(n_hidden=20, activation="sig", init="huang", solver="cod")
    recommended = dict(n_hidden="auto", activation="sig", init="standardized", solver="ridge")
    return [
        ("dx", "ΔX from X (thesis)", lambda d: d["xyz_mm"][:, :1] / 1000, lambda d: d["error_mm"][:, 0], thesis_kw),
        ("dy", "ΔY from Y (thesis)", lambda d: d["xyz_mm"][:, 1:2] / 1000, lambda d: d["error_mm"][:, 1], thesis_kw),
        ("dz", "ΔZ from Z (thesis)", lambda d: d["xyz_mm"][:, 2:3] / 1000, lambda d: d["error_mm"][:, 2], thesis_kw),
        ("abs", "|e| from XYZ (thesis)", lambda d: d["xyz_mm"] / 1000,
         lambda d: np.linalg.norm(d["error_mm"], axis=1), thesis_kw),
        ("xyz", "XYZ -> (ΔX,ΔY,ΔZ)", lambda d: d["xyz_mm"] / 1000, lambda d: d["error_mm"], recommended),
        ("joints", "joints -> (ΔX,ΔY,ΔZ)", lambda d: d["q"], lambda d: d["error_mm"], recommended),
    ]


def run_simulation(ds: dict, key: str, seed: int) -> dict:
    """One simulation on one dataset: first N_TRAIN rows train, the rest test."""
    from elmcal.calibration.elm import ELMRegressor

    spec = {s[0]: s for s in _simulation_specs()}[key]
    X, Y = spec[2](ds), spec[3](ds)
    n = min(N_TRAIN, len(X) - 1)
    est = ELMRegressor(random_state=seed, **spec[4])
    est.fit(X[:n], Y[:n])
    t0 = time.perf_counter()
    pred_test = est.predict(X[n:])
    test_time = time.perf_counter() - t0
    res_train = Y[:n] - est.predict(X[:n])
    res_test = Y[n:] - pred_test
    rn = np.linalg.norm(np.asarray(res_test, float).reshape(len(res_test), -1), axis=1)
    before = np.linalg.norm(np.asarray(Y[n:], float).reshape(len(res_test), -1), axis=1)
    return {"train_rmse_mm": _vec_rmse(res_train), "test_rmse_mm": _vec_rmse(res_test),
            "test_mean_abs_mm": float(rn.mean()), "test_max_abs_mm": float(rn.max()),
            "target_rms_mm": _vec_rmse(Y[n:]), "train_time_s": est.fit_report_.train_time_s,
            "test_time_s": test_time, "hidden": est.hidden_, "alpha": est.alpha_,
            "abs_test_residual_mm": rn, "abs_test_before_mm": before}


def study(n_seeds: int = 20, first_seed: int = 1, progress=None) -> dict:
    """All six simulations over n_seeds seeds (each seed draws a new dataset and new
    ELM weights). Returns per simulation the mean and spread over seeds, and the
    per-instance residuals of the first seed (for the plots). ``progress(stage, fraction)``
    is called once per seed (see elmcal.progress)."""
    t0 = time.perf_counter()
    specs = _simulation_specs()
    runs = {k: [] for k, *_ in specs}
    unreachable = []
    first = {}
    for s in range(first_seed, first_seed + n_seeds):
        notify(progress, f"seed {s - first_seed + 1}/{n_seeds}", (s - first_seed) / n_seeds)
        ds = make_dataset(s)
        unreachable.append(ds["n_unreachable"])
        for key, *_ in specs:
            r = run_simulation(ds, key, s)
            runs[key].append(r)
            if s == first_seed:
                first[key] = r
    sims = {}
    for key, desc, *_ in specs:
        rs = runs[key]
        agg = lambda f: np.array([r[f] for r in rs], float)
        sims[key] = {
            "description": desc,
            "train_rmse_mm": float(agg("train_rmse_mm").mean()),
            "train_rmse_mm_std": float(agg("train_rmse_mm").std(ddof=1)) if len(rs) > 1 else 0.0,
            "test_rmse_mm": float(agg("test_rmse_mm").mean()),
            "test_rmse_mm_std": float(agg("test_rmse_mm").std(ddof=1)) if len(rs) > 1 else 0.0,
            "test_mean_abs_mm": float(agg("test_mean_abs_mm").mean()),
            "test_max_abs_mm": float(agg("test_max_abs_mm").mean()),
            "target_rms_mm": float(agg("target_rms_mm").mean()),
            "train_time_s": float(agg("train_time_s").mean()),
            "test_time_s": float(agg("test_time_s").mean()),
            "hidden": [int(r["hidden"]) for r in rs],
            "thesis_train_rmse_mm": THESIS_TABLE.get(key, (None, None))[0],
            "thesis_test_rmse_mm": THESIS_TABLE.get(key, (None, None))[1],
        }
    return {"seeds": n_seeds, "first_seed": first_seed, "n_poses": N_POSES, "n_train": N_TRAIN,
            "unreachable_per_seed_max": int(max(unreachable)), "simulations": sims,
            "elapsed_s": time.perf_counter() - t0, "_first": first}
