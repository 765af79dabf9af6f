"""Calibration from real measurements: registration of the tracker frame,
kinematic identification (C++ core), learned residuals on top (an ELM on joints,
or a physically shaped joint-space model dp = J(q) dq(q)), model choice by
cross-validation, and the calibration file that `evaluate` and re-registration use.

Frames: measured points P live in the tracker (measurement) frame; every model
predicts the point in the robot's base frame, and the registration T_meas_base
maps it into the tracker frame. Learned residuals are kept in the base frame so
that they survive a new registration (the tracker moves between sessions)."""
from __future__ import annotations

import json
import time
import xml.etree.ElementTree as ET

import numpy as np

from . import InputError, RobotModel, _core
from .elm import ELMRegressor
from .io import write_text_atomic

CANDIDATES = ("nominal", "kinematic", "learned", "hybrid", "hybrid_xyz", "hybrid_jacobian")
FORMAT = "elmcal-calibration"
VERSION = 1


def kabsch(A, B):
    """R, t minimising |R A_i + t - B_i| (Kabsch/Umeyama without scale)."""
    a, b = A.mean(axis=0), B.mean(axis=0)
    U, _, Vt = np.linalg.svd((A - a).T @ (B - b))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, b - R @ a


def _T(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def check_inputs(Q, P_mm, what="data"):
    Q, P = np.asarray(Q, float), np.asarray(P_mm, float)
    if Q.ndim != 2 or P.shape != (len(Q), 3):
        raise InputError(f"{what}: joints {Q.shape} and measured points {P.shape} do not match")
    if len(Q) < 12:
        raise InputError(f"{what}: {len(Q)} poses are too few to calibrate (need at least 12)")
    if not (np.isfinite(Q).all() and np.isfinite(P).all()):
        raise InputError(f"{what}: non-finite joints or measured points")
    span = np.ptp(P, axis=0).max()
    if span < 5.0 and np.abs(P).max() < 10.0:
        raise InputError(f"{what}: measured points span only {span:.3g} — they look like metres; "
                         "measurement files are in millimetres")
    return Q, P


def points_base(robot: RobotModel, Q, p_tip_m):
    """The measured point [m] in the base frame for joints Q."""
    T = robot.fk_chain(Q)
    return np.einsum("nij,j->ni", T[:, :3, :3], p_tip_m) + T[:, :3, 3]


def register(robot, Q, P_mm, p_tip0_mm=(0, 0, 0), robust=False):
    """Tracker -> base transform and measured point on the flange: Kabsch start,
    then least squares through the kinematic model (base + tool point only)."""
    Q, P = check_inputs(Q, P_mm, "registration")
    p0 = np.asarray(p_tip0_mm, float) / 1000.0
    R, t = kabsch(points_base(robot, Q, p0), P / 1000.0)
    opts = _core.IdentificationOptions(joint_origins=False, zero_offsets=False, base=True, tool_point=True,
                                       huber_m=_huber(robust))
    return _core.identify(robot, Q, P / 1000.0, _T(R, t), p0, opts)


def _huber(robust):
    return 0.0003 if robust else 0.0  # 0.3 mm: a few times a good tracker's noise


def identify(robot, Q, P_mm, start, robust=False):
    """Full kinematic identification starting from a registration result."""
    Q, P = check_inputs(Q, P_mm, "identification")
    opts = _core.IdentificationOptions(huber_m=_huber(robust))
    return _core.identify(robot, Q, P / 1000.0, start.T_meas_base, np.asarray(start.p_tip), opts)


# --- residual models (base frame, mm) ------------------------------------------------

class JacobianResidual:
    """dp = J(q) dq(q) with dq(q) = W^T phi(q): joint corrections shaped by the
    arm's own Jacobian; phi are random sigmoid features of the standardised joints."""

    def __init__(self, n_features=30, alpha=1e-3, seed=0):
        self.n_features, self.alpha, self.seed = n_features, alpha, seed

    def _phi(self, Q):
        Z = (Q - self.mean_) / self.scale_
        return 1.0 / (1.0 + np.exp(-(Z @ self.A_.T + self.b_)))

    def _design(self, robot, Q):
        Jp = robot.with_tool(_T(np.eye(3), self.p_tip_)).jacobian(Q)[:, :3, :]   # N x 3 x dof, base frame
        F = self._phi(Q)                                                          # N x L
        return np.einsum("nij,nl->nijl", Jp, F).reshape(len(Q) * 3, -1)          # (3N) x (dof L)

    def fit(self, robot, Q, R_mm, p_tip_m):
        rng = np.random.default_rng(self.seed)
        self.mean_, self.scale_ = Q.mean(axis=0), Q.std(axis=0) + 1e-9
        self.A_ = rng.normal(size=(self.n_features, Q.shape[1]))
        self.b_ = rng.uniform(-1, 1, self.n_features)
        self.p_tip_ = np.asarray(p_tip_m, float)
        D = self._design(robot, Q)
        G = D.T @ D
        lam = self.alpha * np.trace(G) / len(G)
        self.W_ = np.linalg.solve(G + lam * np.eye(len(G)), D.T @ (R_mm.reshape(-1) / 1000.0))
        return self

    def predict(self, robot, Q):
        return (self._design(robot, Q) @ self.W_).reshape(len(Q), 3) * 1000.0

    def to_json(self):
        return {"type": "jacobian", "n_features": self.n_features, "alpha": self.alpha, "seed": self.seed,
                "mean": self.mean_.tolist(), "scale": self.scale_.tolist(), "A": self.A_.tolist(),
                "b": self.b_.tolist(), "p_tip_m": self.p_tip_.tolist(), "W": self.W_.tolist()}

    @classmethod
    def from_json(cls, d):
        m = cls(d["n_features"], d["alpha"], d["seed"])
        for k in ("mean", "scale", "A", "b", "W"):
            setattr(m, k + "_", np.asarray(d[k], float))
        m.p_tip_ = np.asarray(d["p_tip_m"], float)
        return m


class ElmResidual:
    """An ELM predicting the residual [mm] in the base frame, from the joints [deg]
    (inputs="joints") or from the point the kinematic model predicts [mm] (inputs="xyz")."""

    def __init__(self, inputs="joints"):
        if inputs not in ("joints", "xyz"):
            raise InputError(f"residual inputs must be 'joints' or 'xyz', got '{inputs}'")
        self.inputs = inputs

    def _X(self, robot, Q):
        if self.inputs == "joints":
            return np.degrees(Q)
        return points_base(robot, Q, self.p_tip_) * 1000.0

    def fit(self, robot, Q, R_mm, p_tip_m, seed=0):
        self.p_tip_ = np.asarray(p_tip_m, float)
        self.est_ = ELMRegressor(n_hidden="auto", init="standardized", solver="ridge", random_state=seed)
        self.est_.fit(self._X(robot, Q), R_mm)
        self.elm_ = self.est_.elm_
        return self

    def predict(self, robot, Q):
        return self.elm_.predict(self._X(robot, Q))

    def to_json(self):
        meta = _core.ModelMeta()
        meta.inputs = ([f"j{i + 1}_deg" for i in range(self.elm_.n_inputs)] if self.inputs == "joints"
                       else ["x_mm", "y_mm", "z_mm"])
        meta.outputs = ["dx_mm", "dy_mm", "dz_mm"]
        meta.n_train = self.est_.n_train_
        return {"type": "elm", "inputs": self.inputs, "p_tip_m": self.p_tip_.tolist(),
                "model": json.loads(_core.model_to_json(self.elm_, meta))}

    @classmethod
    def from_json(cls, d):
        import os
        import tempfile

        m = cls(d.get("inputs", "joints"))
        m.p_tip_ = np.asarray(d.get("p_tip_m", [0, 0, 0]), float)
        fd, path = tempfile.mkstemp(suffix=".json")
        os.close(fd)
        try:
            with open(path, "w") as f:
                json.dump(d["model"], f)
            m.elm_, _ = _core.load_model(path)
        finally:
            os.unlink(path)
        return m


# --- a calibration: robot + registration + optional residual -------------------------

class Calibration:
    def __init__(self, kind, robot, T_meas_base, p_tip_m, residual=None, domain=None, nominal=None):
        self.kind, self.robot, self.T_meas_base = kind, robot, np.asarray(T_meas_base, float)
        self.p_tip = np.asarray(p_tip_m, float)
        self.residual, self.domain, self.nominal = residual, domain, nominal

    def in_domain(self, Q):
        if self.domain is None:
            return np.ones(len(Q), bool)
        lo, hi = np.asarray(self.domain["lower"]), np.asarray(self.domain["upper"])
        Qd = np.degrees(Q)
        ok = np.all((Qd >= lo) & (Qd <= hi), axis=1)
        S = np.asarray(self.domain["samples"])
        r = self.domain["max_distance"]
        for i in np.where(ok)[0]:
            ok[i] = np.min(np.sum((S - Qd[i]) ** 2, axis=1)) <= r * r
        return ok

    def predict_base_mm(self, Q):
        """Predicted point in the base frame [mm]; residuals only inside their domain."""
        p = points_base(self.robot, Q, self.p_tip) * 1000.0
        if self.residual is not None:
            ok = self.in_domain(Q)
            if ok.any():
                p[ok] += self.residual.predict(self.robot, Q[ok])
        return p

    def predict_mm(self, Q, T_meas_base=None):
        T = self.T_meas_base if T_meas_base is None else T_meas_base
        return self.predict_base_mm(Q) @ T[:3, :3].T + T[:3, 3] * 1000.0

    def reregister(self, Q, P_mm):
        """A new tracker set-up from a few poses: Kabsch on the predicted points."""
        R, t = kabsch(self.predict_base_mm(Q) / 1000.0, np.asarray(P_mm, float) / 1000.0)
        c = Calibration(self.kind, self.robot, _T(R, t), self.p_tip, self.residual, self.domain, self.nominal)
        return c

    # file
    def to_json(self, extra=None):
        return {"format": FORMAT, "version": VERSION, "kind": self.kind,
                "robot": {"name": self.robot.name, "nominal_urdf_digest": self.nominal.urdf_digest(),
                          "calibrated_urdf": self.robot.urdf},
                "registration": {"T_meas_base": self.T_meas_base.tolist(), "p_tip_mm": (self.p_tip * 1000).tolist()},
                "residual": None if self.residual is None else self.residual.to_json(),
                "domain": self.domain, "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                **(extra or {})}

    def save(self, path, extra=None):
        write_text_atomic(path, json.dumps(self.to_json(extra), indent=1))

    @classmethod
    def load(cls, path):
        try:
            with open(path) as f:
                d = json.load(f)
        except OSError as e:
            raise InputError(f"cannot open calibration file '{path}': {e.strerror}") from None
        except json.JSONDecodeError as e:
            raise InputError(f"calibration file '{path}': not valid JSON (truncated or corrupt): {e}") from None
        if d.get("format") != FORMAT:
            raise InputError(f"'{path}' is not an elmcal calibration file")
        if d.get("version") != VERSION:
            raise InputError(f"calibration file '{path}': version {d.get('version')} is not supported (reads {VERSION})")
        try:
            robot = RobotModel.from_urdf_string(d["robot"]["calibrated_urdf"], "", "", f"{path}: calibrated_urdf")
            res = d["residual"]
            residual = None if res is None else (JacobianResidual.from_json(res) if res["type"] == "jacobian"
                                                 else ElmResidual.from_json(res))
            reg = d["registration"]
            return cls(d["kind"], robot, reg["T_meas_base"], np.asarray(reg["p_tip_mm"]) / 1000.0, residual,
                       d["domain"], robot), d
        except KeyError as e:
            raise InputError(f"calibration file '{path}': missing field {e}") from None


def calibrated_urdf(nominal: RobotModel, ident) -> str:
    """The nominal URDF with the identified joint origin deltas and zero offsets
    (a zero offset is folded into the origin rotation about the joint axis)."""
    root = ET.fromstring(nominal.urdf)
    est = {p.name: p.value for p in ident.params if p.identified}
    for j in root.iter("joint"):
        name = j.get("name")
        d = np.array([est.get(f"{name}.origin_{a}", 0.0) for a in ("x", "y", "z")])
        r = np.array([est.get(f"{name}.origin_r{a}", 0.0) for a in ("x", "y", "z")])
        z = est.get(f"{name}.zero", 0.0)
        if not (d.any() or r.any() or z):
            continue
        o = j.find("origin")
        if o is None:
            o = ET.SubElement(j, "origin")
        xyz = np.array([float(v) for v in o.get("xyz", "0 0 0").split()])
        rpy = np.array([float(v) for v in o.get("rpy", "0 0 0").split()])
        R = _core.rpy_to_matrix(*rpy) @ _core.rpy_to_matrix(*r)
        if z:
            ax = j.find("axis")
            a = np.array([float(v) for v in ax.get("xyz").split()])
            a = a / np.linalg.norm(a)
            K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
            R = R @ (np.eye(3) + np.sin(z) * K + (1 - np.cos(z)) * K @ K)
        rr = np.array([np.arctan2(R[2, 1], R[2, 2]), -np.arcsin(np.clip(R[2, 0], -1, 1)), np.arctan2(R[1, 0], R[0, 0])])
        o.set("xyz", " ".join(f"{v:.12g}" for v in xyz + d))
        o.set("rpy", " ".join(f"{v:.15g}" for v in rr))
    return ET.tostring(root, encoding="unicode")


def error_stats(E_mm):
    d = np.linalg.norm(E_mm, axis=1)
    return {"mean_mm": float(d.mean()), "rms_mm": float(np.sqrt(np.mean(d ** 2))),
            "p95_mm": float(np.percentile(d, 95)), "max_mm": float(d.max())}


def fit_candidate(kind, nominal, Q, P_mm, p_tip0_mm, robust=False, seed=0, reg=None):
    """Fit one candidate model on (Q, P). Returns (Calibration, info)."""
    reg = reg or register(nominal, Q, P_mm, p_tip0_mm, robust)
    info = {"registration_rms_mm": reg.rms_final_m * 1000}
    if kind in ("nominal", "learned"):
        robot, T, p = nominal, reg.T_meas_base, np.asarray(reg.p_tip)
    else:
        ident = identify(nominal, Q, P_mm, reg, robust)
        info["identification"] = ident
        robot = RobotModel.from_urdf_string(calibrated_urdf(nominal, ident), "", nominal.tip_link, "calibrated")
        T, p = ident.T_meas_base, np.asarray(ident.p_tip)
    cal = Calibration(kind, robot, T, p, nominal=nominal)
    if kind in ("learned", "hybrid", "hybrid_xyz", "hybrid_jacobian"):
        Pb = (np.asarray(P_mm) / 1000.0 - T[:3, 3]) @ T[:3, :3]  # measured points in the base frame [m]
        R_mm = Pb * 1000.0 - points_base(robot, Q, p) * 1000.0
        if kind == "hybrid_jacobian":
            cal.residual = JacobianResidual(seed=seed).fit(robot, Q, R_mm, p)
        else:
            cal.residual = ElmResidual("xyz" if kind == "hybrid_xyz" else "joints").fit(robot, Q, R_mm, p, seed=seed)
        dom = _core.Domain.from_samples(np.degrees(Q), 0.05, 2.0)
        cal.domain = {"lower": dom.lower.tolist(), "upper": dom.upper.tolist(), "samples": dom.samples.tolist(),
                      "max_distance": dom.max_distance}
    return cal, info


def cross_validate(nominal, Q, P_mm, p_tip0_mm, kinds=CANDIDATES, k=5, robust=False, seed=0, max_fit=3000):
    """k-fold CV of each candidate on the training data: mean / p95 / max error [mm].
    Each fold fits everything (registration included) on the other folds; at most
    `max_fit` poses (evenly spaced) are used to fit a fold, to bound the time."""
    n = len(Q)
    idx = np.random.default_rng(seed).permutation(n)
    folds = np.array_split(idx, k)
    errs = {kd: [] for kd in kinds}
    for f in range(k):
        te = folds[f]
        tr = np.concatenate([folds[g] for g in range(k) if g != f])
        tr = tr[np.linspace(0, len(tr) - 1, min(max_fit, len(tr))).astype(int)]
        reg = register(nominal, Q[tr], P_mm[tr], p_tip0_mm, robust)
        for kd in kinds:
            cal, _ = fit_candidate(kd, nominal, Q[tr], P_mm[tr], p_tip0_mm, robust, seed, reg=reg)
            errs[kd].append(P_mm[te] - cal.predict_mm(Q[te]))
    return {kd: error_stats(np.vstack(errs[kd])) for kd in kinds}


def calibrate(nominal, Q, P_mm, p_tip0_mm=(0, 0, 0), kinds=CANDIDATES, k=5, robust=False, seed=0):
    """Choose among the candidates by k-fold CV (smallest mean error), then fit the
    chosen one on all the data. Returns (Calibration, report)."""
    Q, P_mm = check_inputs(Q, P_mm)
    t0 = time.perf_counter()
    cv = cross_validate(nominal, Q, P_mm, p_tip0_mm, kinds, k, robust, seed)
    chosen = min(cv, key=lambda kd: cv[kd]["mean_mm"])
    cal, info = fit_candidate(chosen, nominal, Q, P_mm, p_tip0_mm, robust, seed)
    report = {"cv": cv, "chosen": chosen, "n": int(len(Q)), "k": k, "time_s": time.perf_counter() - t0,
              "registration_rms_mm": info["registration_rms_mm"]}
    ident = info.get("identification")
    if ident is not None:
        report["identification"] = {
            "rank": ident.rank, "observability_index": ident.observability_index,
            "condition_number": ident.condition_number, "rms_start_mm": ident.rms_start_m * 1000,
            "rms_final_mm": ident.rms_final_m * 1000, "outliers": len(ident.outliers), "time_s": ident.time_s,
            "params": [{"name": p.name, "value": p.value, "std": p.std, "identified": p.identified,
                        "reason": p.reason} for p in ident.params]}
    return cal, report


def nominal_for(d: dict) -> RobotModel | None:
    """The shipped nominal robot whose URDF digest the calibration file names."""
    from . import load_robot, preset_names

    for name in preset_names():
        r = load_robot(name)
        if r.urdf_digest() == d["robot"]["nominal_urdf_digest"]:
            return r
    return None


def registered_nominal_mm(nominal, Q_fit, P_fit, Q_eval, p0_mm):
    """The nominal robot registered on (Q_fit, P_fit), predicting Q_eval [mm]."""
    if len(Q_fit) >= 12:
        reg = register(nominal, Q_fit, P_fit, p0_mm)
        T, p = reg.T_meas_base, np.asarray(reg.p_tip)
    else:  # too few poses to fit the point too: Kabsch with the start point
        p = np.asarray(p0_mm, float) / 1000
        R, t = kabsch(points_base(nominal, Q_fit, p), np.asarray(P_fit) / 1000)
        T = _T(R, t)
    return (points_base(nominal, Q_eval, p) @ T[:3, :3].T + T[:3, 3]) * 1000


def evaluate_file(path, data: dict, data_path="data", reregister=0) -> dict:
    """before: the nominal robot registered on the data; after: the calibration.
    With reregister = N, both are registered anew on N poses spread evenly over the
    file (a new tracker set-up) and evaluated on the others; otherwise the
    calibration keeps its own registration and the nominal is registered on all."""
    from . import measurements as M

    cal, d = Calibration.load(path)
    Q = np.radians(M.require(data, "joints_deg", data_path, "evaluation"))
    P = M.require(data, "measured_mm", data_path, "evaluation")
    if Q.shape[1] != cal.robot.dof:
        raise InputError(f"{data_path}: {Q.shape[1]} joint columns, the calibration's robot has {cal.robot.dof}")
    nominal = nominal_for(d)
    if nominal is None:
        raise InputError(f"{path}: its nominal robot (URDF digest {d['robot']['nominal_urdf_digest']}) is not a "
                         "shipped preset; evaluate needs it for the 'before' figures")
    p0 = np.asarray(d["registration"]["p_tip_mm"])
    ev = np.ones(len(Q), bool)
    if reregister:
        if not 3 <= reregister <= len(Q) - 3:
            raise InputError(f"--reregister {reregister}: need at least 3 poses and some left to evaluate "
                             f"(the file has {len(Q)})")
        fit = np.unique(np.linspace(0, len(Q) - 1, reregister).astype(int))
        ev[fit] = False
        cal = cal.reregister(Q[fit], P[fit])
        before = P[ev] - registered_nominal_mm(nominal, Q[fit], P[fit], Q[ev], p0)
    else:
        before = P - registered_nominal_mm(nominal, Q, P, Q, p0)
    after = P[ev] - cal.predict_mm(Q[ev])
    out = {"n": int(ev.sum()), "before": error_stats(before), "after": error_stats(after), "kind": cal.kind,
           "in_domain_fraction": float(cal.in_domain(Q[ev]).mean()) if cal.residual is not None else 0.0,
           "robot": d["robot"]["name"]}
    if reregister:
        out["reregistered_on"] = int(len(Q) - ev.sum())
    return out


def compensate(cal: Calibration, nominal: RobotModel, targets_mm, orientation_deg, seed_q=None,
               max_iterations=10, tol_mm=1e-4, max_correction_mm=10.0):
    """Joint commands for a controller that runs the nominal kinematics, so that the
    measured point lands on targets given in the measurement (tracker/cell) frame
    [mm], as the calibration predicts: in the calibration's base frame,
    command = target - e(command) with e(c) = f_cal(IK_nominal(c)) - c. (The base
    frame is defined only together with the identified chain; the measurement frame
    and the joints are what is well defined.) The residual's domain guard applies
    inside f_cal. Returns commanded TCP positions for the nominal controller [mm],
    joints [deg], iterations and a status per target ('ok', 'clamped',
    'not_converged', 'unreachable')."""
    from . import NumericIK, comau

    tool = _T(np.eye(3), cal.p_tip)
    robot = nominal.with_tool(tool)
    ik = NumericIK(robot, tol_position_m=1e-8, tol_orientation_rad=1e-8)
    R = comau.pos_to_transform(0, 0, 0, *orientation_deg)[:3, :3]
    Tm = np.linalg.inv(cal.T_meas_base)
    X = np.atleast_2d(np.asarray(targets_mm, float)) @ Tm[:3, :3].T + Tm[:3, 3] * 1000.0
    q = np.zeros(robot.dof) if seed_q is None else np.asarray(seed_q, float)
    out_c, out_q, out_it, out_st = [], [], [], []
    for p_t in X:
        c, status, it = p_t.copy(), "not_converged", 0
        for it in range(1, max_iterations + 1):
            T = _T(R, c / 1000.0)
            r = ik.solve(T, q)
            if r.status != elmcal_ok():
                status = "unreachable"
                break
            q = np.asarray(r.q)
            e = cal.predict_base_mm(q[None])[0] - c
            c_new = p_t - e
            corr = np.linalg.norm(c_new - p_t)
            clamped = corr > max_correction_mm
            if clamped:
                c_new = p_t + (c_new - p_t) * (max_correction_mm / corr)
            step = np.linalg.norm(c_new - c)
            c = c_new
            if step < tol_mm:
                status = "clamped" if clamped else "ok"
                break
        if status != "unreachable":
            r = ik.solve(_T(R, c / 1000.0), q)
            if r.status != elmcal_ok():
                status = "unreachable"
            else:
                q = np.asarray(r.q)
        out_c.append(c)
        out_q.append(np.degrees(q))
        out_it.append(it)
        out_st.append(status)
    return {"xyz_mm": np.array(out_c), "joints_deg": np.array(out_q), "iterations": np.array(out_it),
            "status": out_st}


def elmcal_ok():
    from . import IkStatus

    return IkStatus.ok
