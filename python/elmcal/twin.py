"""A digital twin that behaves like a real robot: geometric deviations, joint
compliance under gravity and payload, gear backlash, thermal expansion,
repeatability jitter and laser-tracker noise. Configured from a TOML file;
presets ``thesis`` (link lengths only) and ``realistic`` (all of the above) for the
NS 12-1.85, ``ur10`` (geometry and the gears' transmission errors, harmonics of the
joint angle) for the UR10."""
from __future__ import annotations

import os
from importlib import resources

import numpy as np

from . import GeometricPerturbation, InputError, JointPerturbation, RobotModel
from .io import read_text

try:
    import tomllib
except ImportError:  # Python < 3.11
    import tomli as tomllib

SECTIONS = {"geometry", "transmission", "compliance", "backlash", "thermal", "repeatability", "measurement"}
G = 9.80665


def preset_names() -> list[str]:
    folder = resources.files("elmcal") / "twins"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_config(name_or_path: str) -> dict:
    """A twin configuration from a preset name or a TOML file."""
    if name_or_path in preset_names():
        text = (resources.files("elmcal") / "twins" / f"{name_or_path}.toml").read_text()
        src = f"twin preset '{name_or_path}'"
    elif os.path.exists(name_or_path):
        text = read_text(name_or_path, "twin file")
        src = name_or_path
    else:
        raise InputError(f"twin '{name_or_path}' is neither a preset ({', '.join(preset_names())}) nor a file")
    try:
        cfg = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{src}: not valid TOML: {e}") from None
    unknown = set(cfg) - SECTIONS
    if unknown:
        raise InputError(f"{src}: unknown section(s) {sorted(unknown)} (known: {sorted(SECTIONS)})")
    cfg["_source"] = src
    return cfg


def _vec(cfg, key, n, src):
    v = np.asarray(cfg[key], dtype=float)
    if v.shape != (n,):
        raise InputError(f"{src}: '{key}' needs {n} values, got {v.size}")
    if not np.all(np.isfinite(v)):
        raise InputError(f"{src}: '{key}' has non-finite values")
    return v


class Twin:
    """The "real" robot. ``measure(Q)`` commands joint vectors in order (backlash
    depends on the approach direction) and returns measured TCP positions [m] in
    the robot's world frame."""

    def __init__(self, nominal: RobotModel, config: dict, seed: int = 0):
        self.nominal = nominal
        self.config = config
        src = config.get("_source", "twin config")
        n = nominal.dof
        names = nominal.joint_names
        # geometry (+ thermal growth of every non-zero origin)
        joints = {}
        for jname, d in config.get("geometry", {}).items():
            if jname not in names and jname not in [s.joint_name for s in nominal.segments]:
                raise InputError(f"{src}: geometry names joint '{jname}', which is not in the robot")
            unknown = set(d) - {"origin_xyz_mm", "origin_rpy_deg", "zero_offset_deg", "length_mm"}
            if unknown:
                raise InputError(f"{src}: geometry.{jname}: unknown key(s) {sorted(unknown)}")
            joints[jname] = {
                "xyz": np.asarray(d.get("origin_xyz_mm", [0, 0, 0]), float) / 1000,
                "rpy": np.radians(np.asarray(d.get("origin_rpy_deg", [0, 0, 0]), float)),
                "zero": np.radians(float(d.get("zero_offset_deg", 0.0))),
                "length": float(d.get("length_mm", 0.0)) / 1000,
            }
        th = config.get("thermal", {})
        growth = float(th.get("delta_T_K", 0.0)) * float(th.get("alpha_per_K", 0.0))
        pert = {}
        for s in nominal.segments:
            d = joints.get(s.joint_name, {"xyz": np.zeros(3), "rpy": np.zeros(3), "zero": 0.0, "length": 0.0})
            L = np.linalg.norm(np.asarray(s.T_parent_joint)[:3, 3])
            length = d["length"] + (growth * L if L > 0 else 0.0)
            if any([np.any(d["xyz"]), np.any(d["rpy"]), d["zero"], length]):
                pert[s.joint_name] = JointPerturbation(origin_xyz_m=d["xyz"], origin_rpy_rad=d["rpy"],
                                                       zero_offset=d["zero"], length_m=length)
        self.real = nominal.perturbed(GeometricPerturbation(pert))
        # compliance
        c = config.get("compliance")
        self.stiffness = _vec(c, "stiffness_Nm_per_rad", n, src + ": compliance") if c else None
        self.masses = []
        if c:
            masses, coms = c.get("link_mass_kg", {}), c.get("link_com_mm", {})
            links = nominal.link_names
            for link, m in masses.items():
                if link not in links:
                    raise InputError(f"{src}: compliance.link_mass_kg names link '{link}', which is not in the chain")
                com = np.asarray(coms.get(link, [0, 0, 0]), float) / 1000
                self.masses.append((link, float(m), com))
            if float(c.get("payload_kg", 0.0)) > 0:
                self.masses.append((nominal.tip_link, float(c["payload_kg"]),
                                    np.asarray(c.get("payload_com_mm", [0, 0, 0]), float) / 1000))
        # transmission errors: per joint, harmonics of its own angle [urad]
        self.transmission = []
        for jname, d in config.get("transmission", {}).items():
            if jname not in names:
                raise InputError(f"{src}: transmission names joint '{jname}', which is not an actuated joint")
            unknown = set(d) - {"harmonics", "sin_urad", "cos_urad"}
            if unknown:
                raise InputError(f"{src}: transmission.{jname}: unknown key(s) {sorted(unknown)}")
            h = np.asarray(d.get("harmonics", []), float)
            if h.ndim != 1 or np.any(h != np.round(h)) or np.any(h < 1):
                raise InputError(f"{src}: transmission.{jname}.harmonics must be whole numbers >= 1")
            a = _vec(d, "sin_urad", len(h), f"{src}: transmission.{jname}") * 1e-6
            b = _vec(d, "cos_urad", len(h), f"{src}: transmission.{jname}") * 1e-6
            self.transmission.append((names.index(jname), h, a, b))
        b = config.get("backlash")
        self.play = np.radians(_vec(b, "play_deg", n, src + ": backlash")) if b else np.zeros(n)
        self.rp_sigma = float(config.get("repeatability", {}).get("rp_mm", 0.0)) / 1000 / 3.62
        ms = config.get("measurement", {})
        self.noise_m = float(ms.get("noise_um", 0.0)) * 1e-6
        self.noise_m_per_m = float(ms.get("noise_um_per_m", 0.0)) * 1e-6
        self.tracker = np.asarray(ms.get("tracker_position_mm", [0, 0, 0]), float) / 1000
        self.rng = np.random.default_rng(seed)
        self.q_last = None
        self.direction = np.ones(n)
        # chain order of links and the joint that moves each
        self._links = nominal.link_names
        self._seg = {s.child_link: s for s in nominal.segments}

    @classmethod
    def from_preset(cls, name_or_path: str, nominal: RobotModel, seed: int = 0) -> "Twin":
        return cls(nominal, load_config(name_or_path), seed)

    @property
    def noisy(self) -> bool:
        return self.rp_sigma > 0 or self.noise_m > 0 or self.noise_m_per_m > 0

    def gravity_torque(self, q) -> np.ndarray:
        """Torque [Nm] gravity exerts about each joint axis at q (real geometry)."""
        tau = np.zeros(self.nominal.dof)
        if not self.masses:
            return tau
        frames = {ln: self.real.fk_link(q, ln) for ln in self._links}
        pts = []
        for link, m, com in self.masses:
            T = frames[link]
            pts.append((self._links.index(link), T[:3, :3] @ com + T[:3, 3], m))
        F = lambda m: np.array([0.0, 0.0, -m * G])
        for s in self.nominal.segments:
            if s.q_index < 0:
                continue
            T = frames[s.child_link]
            p, z = T[:3, 3], T[:3, :3] @ np.asarray(s.axis)
            k = self._links.index(s.child_link)
            tau[s.q_index] = sum(np.cross(c - p, F(m)) @ z for (i, c, m) in pts if i >= k)
        return tau

    def achieved_joints(self, q_cmd) -> np.ndarray:
        """Joints the robot really reaches for one command (backlash, compliance)."""
        q = np.asarray(q_cmd, float)
        if self.q_last is not None:
            d = np.sign(q - self.q_last)
            self.direction = np.where(d != 0, d, self.direction)
        self.q_last = q.copy()
        qa = q - 0.5 * self.play * self.direction
        for j, h, a, b in self.transmission:
            qa[j] = qa[j] + a @ np.sin(h * q[j]) + b @ np.cos(h * q[j])
        if self.stiffness is not None:
            qa = qa + self.gravity_torque(qa) / self.stiffness
        return qa

    def measure(self, Q_cmd, noise: bool = True) -> np.ndarray:
        """Command each row of Q_cmd [rad] in order; measured TCP positions [m] (world)."""
        Q_cmd = np.atleast_2d(np.asarray(Q_cmd, float))
        out = np.empty((len(Q_cmd), 3))
        for i, q in enumerate(Q_cmd):
            p = self.real.fk(self.achieved_joints(q))[:3, 3]
            if noise and self.rp_sigma > 0:
                p = p + self.rng.normal(0, self.rp_sigma, 3)
            if noise and (self.noise_m or self.noise_m_per_m):
                sigma = 0.5 * (self.noise_m + self.noise_m_per_m * np.linalg.norm(p - self.tracker))
                p = p + self.rng.normal(0, sigma, 3)
            out[i] = p
        return out
