"""Robot programs for the robot at hand, one place: the format a robot takes (PDL2 for a Comau,
URScript for a Universal Robots arm, the joint CSV for the rest), the URScript writer and its
reader (the tests read programs back). PDL2 is elmcal.control.pdl2."""
from __future__ import annotations

import re

import numpy as np

from elmcal.core import InputError

#: The program formats `export` and `plan --program` write.
FORMATS = ("pdl2", "urscript", "csv")

_UR = re.compile(r"^(ur\d+e?|ur\d+_?e|universal_robots?)\b", re.IGNORECASE)
_COMAU = re.compile(r"^(ns\d|nj\d|nm\d|comau|racer|smart)", re.IGNORECASE)


def vendor_format(robot_name: str) -> str:
    """The program format of a robot by its name: 'pdl2' (Comau: NS, NJ, NM, Racer, Smart),
    'urscript' (Universal Robots: ur3, ur5, ur10, ur16e, ...), else 'csv'."""
    name = str(robot_name).strip()
    if _COMAU.match(name):
        return "pdl2"
    if _UR.match(name):
        return "urscript"
    return "csv"


def choose_format(robot_name: str, fmt: str | None, flag: str = "--format") -> str:
    """The format to write: `fmt` when given (one of FORMATS), else the robot's own. PDL2 for a robot
    that is no Comau, or URScript for one that is no UR, only when asked for by `flag`."""
    own = vendor_format(robot_name)
    if fmt is None or fmt == "auto":
        return own
    if fmt not in FORMATS:
        raise InputError(f"{flag}: '{fmt}' is not one of auto, {', '.join(FORMATS)}")
    return fmt


def require_format(robot_name: str, fmt: str, asked: bool, what: str, how: str = "--format") -> None:
    """A PDL2 or URScript program for a robot of another vendor is refused unless `asked` (`how`
    says how to ask: --format FMT, or the command to use)."""
    own = vendor_format(robot_name)
    if fmt in ("pdl2", "urscript") and fmt != own and not asked:
        names = {"pdl2": "PDL2 (Comau C5G)", "urscript": "URScript (Universal Robots)", "csv": "a joint CSV"}
        kind = {"pdl2": "a Comau", "urscript": "a Universal Robots arm", "csv": "neither a Comau nor a UR"}[own]
        raise InputError(f"{what}: '{robot_name}' is {kind}: its program is {names[own]}, not {names[fmt]}; to write "
                         f"{names[fmt]} anyway give {how} {fmt}")


def write_urscript(path, name: str, joints_deg, what: str = "compensated", a: float = 0.5, v: float = 0.25,
                   dwell_s: float = 0.5, comments=()) -> None:
    """A URScript program that visits the joints (N, 6) [deg] in order with movej (radians, joint
    acceleration `a` [rad/s^2] and speed `v` [rad/s]), `dwell_s` at each: for the measurement or the
    compensated targets. Written atomically."""
    from elmcal.io import write_text_atomic

    Q = np.atleast_2d(np.asarray(joints_deg, float))
    if Q.size == 0:
        raise InputError(f"{path}: no joints to write")
    if not np.isfinite(Q).all():
        raise InputError(f"{path}: non-finite joints: nothing written")
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]{0,62}", name):
        raise InputError(f"URScript program name '{name}': letters, digits and _ (not first), at most 63")
    R = np.radians(Q)
    lines = [f"# {c}" for c in comments] + [f"# elmcal: {len(R)} {what} poses, joints in rad (movej)", f"def {name}():"]
    for i, q in enumerate(R, 1):
        lines.append(f"  movej([{', '.join(f'{x:.9f}' for x in q)}], a={a:g}, v={v:g})  # pose {i}")
        if dwell_s > 0:
            lines.append(f"  sleep({dwell_s:g})")
    lines += ["end", f"{name}()"]
    write_text_atomic(path, "\n".join(lines) + "\n")


def read_urscript_joints(text: str) -> np.ndarray:
    """The joints of every movej([...]) of a URScript program, in order [deg] (N, dof)."""
    rows = [[float(x) for x in m.group(1).split(",")] for m in re.finditer(r"movej\(\[([^\]]*)\]", text)]
    return np.degrees(np.asarray(rows, float))
