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

from elmcal import GeometricPerturbation, InputError, JointPerturbation, JointType, RobotModel
from elmcal.io import read_text

try:
    import tomllib
except ImportError:  # Python < 3.11
    import tomli as tomllib

G = 9.80665


def preset_names() -> list[str]:
    folder = resources.files("elmcal") / "twins"
    return sorted(["thesis"] + [p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml")])


def _thesis_config() -> dict:
    """The thesis's "real" NS 12-1.85 as a twin configuration, from its one definition in the core
    (GeometricPerturbation::thesis: upper arm +2 mm, forearm +3 mm, nothing else)."""
    geometry = {}
    for joint, p in GeometricPerturbation.thesis().joints.items():
        g = {"length_mm": p.length_m * 1e3}
        if p.zero_offset:
            g["zero_offset_deg"] = float(np.degrees(p.zero_offset))
        if np.any(p.origin_xyz_m):
            g["origin_xyz_mm"] = [float(v) * 1e3 for v in p.origin_xyz_m]
        if np.any(p.origin_rpy_rad):
            g["origin_rpy_deg"] = [float(v) for v in np.degrees(p.origin_rpy_rad)]
        geometry[joint] = g
    return {"geometry": geometry, "_source": "twin preset 'thesis' (GeometricPerturbation::thesis)"}


def load_config(name_or_path: str) -> dict:
    """A twin configuration from a preset name or a TOML file."""
    if name_or_path == "thesis":
        return _thesis_config()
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
    cfg["_source"] = src
    return cfg


# The schema of a twin configuration: section -> key -> (kind, lower, upper). Kinds: "num" a number,
# "vec3" three numbers, "vecn" one number per joint, "ints" whole numbers >= 1, "nums" numbers, "table3"
# a table of link -> three numbers, "tablenum" a table of link -> a number. Sections geometry and
# transmission are tables of joint -> these keys.
SCHEMA = {
    "geometry": {"origin_xyz_mm": ("vec3", -100.0, 100.0), "origin_rpy_deg": ("vec3", -10.0, 10.0),
                 "zero_offset_deg": ("num", -10.0, 10.0), "length_mm": ("num", -100.0, 100.0),
                 "zero_offset_mm": ("num", -100.0, 100.0), "scale_ppm": ("num", -1e4, 1e4)},
    "transmission": {"harmonics": ("ints", 1, 1000), "sin_urad": ("nums", -1e5, 1e5), "cos_urad": ("nums", -1e5, 1e5)},
    "compliance": {"stiffness_Nm_per_rad": ("vecn", 1e-3, 1e12), "payload_kg": ("num", 0.0, 1e4),
                   "payload_com_mm": ("vec3", -1e4, 1e4), "link_mass_kg": ("tablenum", 0.0, 1e5),
                   "link_com_mm": ("table3", -1e4, 1e4)},
    "backlash": {"play_deg": ("vecn", 0.0, 10.0)},
    "thermal": {"delta_T_K": ("num", -100.0, 100.0), "alpha_per_K": ("num", 0.0, 1e-3)},
    "repeatability": {"rp_mm": ("num", 0.0, 10.0)},
    "measurement": {"noise_um": ("num", 0.0, 1e5), "noise_um_per_m": ("num", 0.0, 1e5),
                    "tracker_position_mm": ("vec3", -1e6, 1e6)},
}
PER_JOINT = {"geometry", "transmission"}
SECTIONS = set(SCHEMA)


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_value(v, kind, lo, hi, where, dof):
    """One value against its kind and range; a named InputError otherwise."""
    def numbers(x, n=None):
        if not isinstance(x, list) or not all(_is_num(e) for e in x):
            raise InputError(f"{where}: expected a list of numbers, got {type(x).__name__}")
        if n is not None and len(x) != n:
            raise InputError(f"{where}: expected {n} values, got {len(x)}")
        for e in x:
            if not (lo <= e <= hi):  # also refuses nan and inf
                raise InputError(f"{where}: {e!r} is outside the physical range {lo:g}..{hi:g}")
    if kind == "num":
        if not _is_num(v):
            raise InputError(f"{where}: expected a number, got {type(v).__name__}")
        if not (lo <= v <= hi):
            raise InputError(f"{where}: {v!r} is outside the physical range {lo:g}..{hi:g}")
    elif kind == "vec3":
        numbers(v, 3)
    elif kind == "vecn":
        numbers(v, dof)
    elif kind == "nums":
        numbers(v)
    elif kind == "ints":
        numbers(v)
        if any(e != int(e) for e in v):
            raise InputError(f"{where}: expected whole numbers")
    elif kind in ("table3", "tablenum"):
        if not isinstance(v, dict):
            raise InputError(f"{where}: expected a table of link = value, got {type(v).__name__}")
        for link, x in v.items():
            _check_value(x, "vec3" if kind == "table3" else "num", lo, hi, f"{where}.{link}", dof)


def check_config(cfg: dict, src: str, dof: int) -> None:
    """A twin configuration against SCHEMA: no unknown section or key, every value of its type and
    shape and within its physical range; errors name the file and the field."""
    unknown = set(cfg) - SECTIONS - {"_source"}
    if unknown:
        raise InputError(f"{src}: unknown section(s) {sorted(unknown)} (known: {sorted(SECTIONS)})")
    for sec, keys in SCHEMA.items():
        if sec not in cfg:
            continue
        body = cfg[sec]
        if not isinstance(body, dict):
            raise InputError(f"{src}: [{sec}] must be a table, got {type(body).__name__}")
        tables = body.items() if sec in PER_JOINT else [(None, body)]
        for name, d in tables:
            where = f"{src}: [{sec}.{name}]" if name else f"{src}: [{sec}]"
            if not isinstance(d, dict):
                raise InputError(f"{where} must be a table, got {type(d).__name__}")
            bad = set(d) - set(keys)
            if bad:
                raise InputError(f"{where}: unknown key(s) {sorted(bad)} (known: {sorted(keys)})")
            for k, v in d.items():
                kind, lo, hi = keys[k]
                _check_value(v, kind, lo, hi, f"{where}.{k}", dof)
        if sec == "transmission":
            for name, d in body.items():
                n = len(d.get("harmonics", []))
                for k in ("sin_urad", "cos_urad"):
                    if len(d.get(k, [])) != n:
                        raise InputError(f"{src}: [transmission.{name}].{k}: {len(d.get(k, []))} values for {n} harmonics")


def _vec(cfg, key, n, src):
    if key not in cfg:
        raise InputError(f"{src}: '{key}' is missing")
    v = np.asarray(cfg[key], dtype=float)
    if v.shape != (n,):
        raise InputError(f"{src}: '{key}' needs {n} values, got {v.size}")
    if not np.all(np.isfinite(v)):
        raise InputError(f"{src}: '{key}' has non-finite values")
    return v


def _geometry(config: dict, nominal: RobotModel, src: str) -> dict:
    """The twin's geometry section per joint [m, rad]: a prismatic joint takes zero_offset_mm and
    scale_ppm, a rotation zero_offset_deg (the other is a named error)."""
    names = nominal.joint_names
    joints = {}
    for jname, d in config.get("geometry", {}).items():
        if jname not in names and jname not in [s.joint_name for s in nominal.segments]:
            raise InputError(f"{src}: geometry names joint '{jname}', which is not in the robot")
        unknown = set(d) - set(SCHEMA["geometry"])
        if unknown:
            raise InputError(f"{src}: geometry.{jname}: unknown key(s) {sorted(unknown)}")
        prismatic = jname in names and nominal.joint(names.index(jname)).type == JointType.prismatic
        wrong = [k for k in (("zero_offset_deg",) if prismatic else ("zero_offset_mm", "scale_ppm")) if k in d]
        if wrong:
            raise InputError(f"{src}: geometry.{jname}: {wrong[0]} is not a key of a "
                             f"{'prismatic' if prismatic else 'rotating'} joint (a prismatic joint takes "
                             "zero_offset_mm and scale_ppm, a rotation zero_offset_deg)")
        joints[jname] = {
            "xyz": np.asarray(d.get("origin_xyz_mm", [0, 0, 0]), float) / 1000,
            "rpy": np.radians(np.asarray(d.get("origin_rpy_deg", [0, 0, 0]), float)),
            "zero": float(d.get("zero_offset_mm", 0.0)) / 1000 if prismatic
            else np.radians(float(d.get("zero_offset_deg", 0.0))),
            "length": float(d.get("length_mm", 0.0)) / 1000,
            "scale": float(d.get("scale_ppm", 0.0)) * 1e-6,
        }
    return joints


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
        check_config(config, src, n)
        # geometry (+ thermal growth of every non-zero origin)
        joints = _geometry(config, nominal, src)
        th = config.get("thermal", {})
        growth = float(th.get("delta_T_K", 0.0)) * float(th.get("alpha_per_K", 0.0))
        pert = {}
        for s in nominal.segments:
            d = joints.get(s.joint_name, {"xyz": np.zeros(3), "rpy": np.zeros(3), "zero": 0.0, "length": 0.0, "scale": 0.0})
            L = np.linalg.norm(np.asarray(s.T_parent_joint)[:3, 3])
            length = d["length"] + (growth * L if L > 0 else 0.0)
            if any([np.any(d["xyz"]), np.any(d["rpy"]), d["zero"], length, d["scale"]]):
                pert[s.joint_name] = JointPerturbation(origin_xyz_m=d["xyz"], origin_rpy_rad=d["rpy"],
                                                       zero_offset=d["zero"], length_m=length, scale=d["scale"])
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
