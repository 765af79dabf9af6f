"""The measurement CSV: comma separated, one header line, '#' comments.

Columns (units in the names):
- ``pose`` (optional): an identifier;
- ``j1_deg`` ... ``jN_deg``: commanded joints, ``jK_mm`` for a prismatic joint K (a track, a
  lifting torso; RobotModel.joint_columns names a robot's);
- ``x_mm, y_mm, z_mm``: commanded TCP position;
- ``mx_mm, my_mm, mz_mm``: measured TCP position, in the same frame;
- optional ``e1_deg, e2_deg, e3_deg``: commanded TCP orientation (ZYZ, as POS);
- optional ``m2x_mm, m2y_mm, m2z_mm``, ``m3x_mm`` ...: more measured points of the same rigid body
  (markers on the tool), each with its own offset on the tip link (point 1 is ``mx_mm..``);
- optional ``mrx_deg, mry_deg, mrz_deg``: the measured body's orientation (a 6-D measurement), in
  the Euler convention a comment line ``# measured_orientation: XYZ`` names (rigid_body.CONVENTIONS);
  or ``mqw, mqx, mqy, mqz``: the same as a unit quaternion (a motion-capture rigid body);
- optional ``std_mm`` (or ``std_x_mm, std_y_mm, std_z_mm``) and ``std_deg`` (or ``std_rx_deg,
  std_ry_deg, std_rz_deg``): the measurement's standard deviation per pose (weights of the fit);
- optional ``temperature_C``.
A comment line ``# measured_frame: tracker`` says the measured columns are in the
tracker's frame (unregistered, as ``elmcal convert`` writes them).
Either the joints or the commanded XYZ may be absent when the model does not
need them; the measured XYZ is always required for fitting and evaluation.
"""
from __future__ import annotations

import re

import numpy as np

from elmcal.core import InputError
from elmcal.io import atomic_path, excerpt, parse_number, read_text

_FRAME = re.compile(r"#\s*measured[_ ]frame\s*:\s*(\w+)", re.IGNORECASE)
_CONVENTION = re.compile(r"#\s*measured[_ ]orientation\s*:\s*(\w+)", re.IGNORECASE)
#: Physical ranges of a measurement file's fields: beyond them a value is a corrupt field, not a measurement.
MAX_ABS_MM = 1e6
MAX_ABS_DEG = 1e5
#: A rigid body's points per pose (point 1 and m2.. up to this: with an orientation's three, the 63 others the
#: calibration file keeps), and
#: the largest standard deviations a measurement may state (beyond them it is no measurement).
MAX_BODY_POINTS = 61
MAX_STD_MM = 1000.0
MAX_STD_DEG = 10.0

XYZ = ["x_mm", "y_mm", "z_mm"]
MEAS = ["mx_mm", "my_mm", "mz_mm"]
ORI = ["e1_deg", "e2_deg", "e3_deg"]
MEAS_ORI = ["mrx_deg", "mry_deg", "mrz_deg"]
MEAS_QUAT = ["mqw", "mqx", "mqy", "mqz"]
STD = ["std_mm"]
STD_XYZ = ["std_x_mm", "std_y_mm", "std_z_mm"]
STD_DEG = ["std_deg"]
STD_RXYZ = ["std_rx_deg", "std_ry_deg", "std_rz_deg"]
_POINT = re.compile(r"m([0-9]+)([xyz])_mm")
#: A joint column's file unit -> SI (rad, m): degrees for a rotation, mm for a prismatic joint.
JOINT_UNITS = {"deg": np.pi / 180.0, "mm": 1e-3}
_JOINT = re.compile(r"j([0-9]+)_(deg|mm)")


def joint_columns(units) -> list:
    """The joint columns for per-joint units ('deg' or 'mm'): ['j1_mm', 'j2_deg', ...]."""
    return [f"j{i + 1}_{u}" for i, u in enumerate(units)]


def joint_units(robot) -> list:
    """A robot's joint units in files: 'mm' for a prismatic joint, else 'deg'."""
    return units_of(robot.joint_columns)


def to_file_units(Q, units) -> np.ndarray:
    """Joints in SI (rad, m; rows of poses) -> the file's units (deg, mm)."""
    return np.asarray(Q, float) / np.array([JOINT_UNITS[u] for u in units])


def to_si(J, units) -> np.ndarray:
    """Joints in the file's units (deg, mm; rows of poses) -> SI (rad, m)."""
    return np.asarray(J, float) * np.array([JOINT_UNITS[u] for u in units])


def units_of(columns) -> list:
    """The units of joint columns: ['mm', 'deg', ...] of ['j1_mm', 'j2_deg', ...]."""
    return [c.rsplit("_", 1)[1] for c in columns]


def ordered_joint_columns(names, where: str) -> list:
    """The joint columns among `names` (jK_deg, jK_mm) in joint order, or a named error: a joint with
    two columns, or joints that are not j1 .. jN without gaps."""
    number = {c: int(m.group(1)) for c in names if (m := _JOINT.fullmatch(c))}
    cols = sorted(number, key=number.get)
    numbers = [number[c] for c in cols]
    twice = sorted({k for k in numbers if numbers.count(k) > 1})
    if twice:
        raise InputError(f"{where}: joint {twice[0]} has two columns ({[c for c in cols if number[c] == twice[0]]})")
    if cols and numbers != list(range(1, len(cols) + 1)):
        raise InputError(f"{where}: joint columns must be j1 .. j{len(cols)} (each _deg, _mm for a prismatic joint) "
                         f"without gaps, got {cols}")
    return cols


def joints_for(data: dict, robot, path, why: str) -> np.ndarray:
    """The data's joints [rad, m] for `robot`, or a named error: no joint columns, another number of
    joints, or a column in the other unit (jK_deg on a prismatic joint, jK_mm on a rotation)."""
    Q = require(data, "joints", path, why)
    if Q.shape[1] != robot.dof:
        raise InputError(f"{path}: {Q.shape[1]} joint columns, robot '{robot.name}' has {robot.dof} joints")
    for got, want, name in zip(joint_columns(data["joint_units"]), robot.joint_columns, robot.joint_names):
        if got != want:
            kind = "prismatic" if want.endswith("_mm") else "a rotation"
            raise InputError(f"{path}: column {got}: joint {name!r} of robot '{robot.name}' is {kind}, its column "
                             f"is {want} ({'mm' if kind == 'prismatic' else 'degrees'})")
    return Q


#: A pose id is at most this many characters.
MAX_POSE_ID = 64


def check_pose_id(pid, where: str) -> str:
    """A pose id as text, or a named error: not empty, at most MAX_POSE_ID characters, no comma (the
    separator), quote or control character. Never rewritten: an id a file gives is the id it keeps."""
    t = str(pid)
    bad = next((c for c in t if c in ',"' or ord(c) < 32 or ord(c) == 127), None)
    if not t.strip():
        raise InputError(f"{where}: a pose id is empty")
    if len(t) > MAX_POSE_ID:
        raise InputError(f"{where}: pose id '{excerpt(t, 30)}' has {len(t)} characters (at most {MAX_POSE_ID})")
    if bad is not None:
        raise InputError(f"{where}: pose id '{excerpt(t, 30)}' holds {bad!r} (no comma, quote or control character)")
    return t


def _body_groups(other_points_mm, measured_orientation_deg, orientation_convention, measured_quaternion, std_mm,
                 std_deg, comments):
    """write's column groups beyond point 1 (names, values), and the comments with the orientation's convention."""
    if measured_orientation_deg is not None:
        if orientation_convention is None:
            raise InputError("measurements.write: a measured orientation needs its Euler convention")
        comments = list(comments) + [f"measured_orientation: {orientation_convention}"]
    groups = []
    if other_points_mm is not None:
        o = np.asarray(other_points_mm, float)
        groups = [([f"m{k + 2}x_mm", f"m{k + 2}y_mm", f"m{k + 2}z_mm"], o[:, k, :]) for k in range(o.shape[1])]
    column = lambda v: None if v is None else np.reshape(v, (-1, 1))
    groups += [(MEAS_ORI, measured_orientation_deg), (MEAS_QUAT, measured_quaternion), (STD, column(std_mm)),
               (STD_DEG, column(std_deg))]
    return groups, comments


def write(path, *, joints=None, joint_units=None, xyz_mm=None, measured_mm=None, orientation_deg=None, pose=None,
          comments=(), temperature_C=None, other_points_mm=None, measured_orientation_deg=None,
          orientation_convention=None, std_mm=None, std_deg=None, measured_quaternion=None):
    """Write a measurement CSV atomically. Arrays have one row per pose; `joints` in SI (rad, m),
    written in `joint_units` (per joint 'deg' or 'mm'; default: all 'deg'; joint_units(robot));
    `other_points_mm` (N, K-1, 3) the body's points 2..K; `measured_orientation_deg` (N, 3) in the
    Euler `orientation_convention` (or `measured_quaternion` (N, 4): w, x, y, z); `std_mm`, `std_deg`
    (N,) per pose."""
    cols, data = [], []
    body_groups, comments = _body_groups(other_points_mm, measured_orientation_deg, orientation_convention,
                                         measured_quaternion, std_mm, std_deg, comments)
    n = None
    if joints is not None:
        joints = np.atleast_2d(np.asarray(joints, float))
        joint_units = list(joint_units) if joint_units is not None else ["deg"] * joints.shape[1]
        if len(joint_units) != joints.shape[1]:
            raise InputError(f"measurements.write: {len(joint_units)} joint units for {joints.shape[1]} joints")
        joints = to_file_units(joints, joint_units)
    for names, arr in ((None if joints is None else joint_columns(joint_units), joints), (XYZ, xyz_mm),
                       (ORI, orientation_deg), (MEAS, measured_mm), *body_groups,
                       (["temperature_C"], None if temperature_C is None else np.reshape(temperature_C, (-1, 1)))):
        if arr is None:
            continue
        a = np.atleast_2d(np.asarray(arr, float))
        if a.shape[1] != len(names):
            raise InputError(f"measurements.write: {names[0]}...: expected {len(names)} columns, got {a.shape[1]}")
        if n is not None and len(a) != n:
            raise InputError(f"measurements.write: column groups have {n} and {len(a)} rows")
        n = len(a)
        cols += names
        data.append(a)
    if n is None:
        raise InputError("measurements.write: nothing to write")
    body = np.hstack(data)
    ids = list(pose) if pose is not None else list(range(1, n + 1))
    if len(ids) != n:
        raise InputError(f"measurements.write: {len(ids)} pose ids for {n} poses")
    ids = [check_pose_id(p, f"{path}: pose {i + 1}") for i, p in enumerate(ids)]
    lines = [f"# {c}" for c in comments] + [",".join(["pose"] + cols)]
    # values to the micrometre / micro-degree; a standard deviation to 6 significant digits (a tracker's are microns)
    fmt = ["{:.6g}" if c.startswith("std_") else "{:.6f}" for c in cols]
    lines += [",".join([str(ids[i])] + [f.format(v) for f, v in zip(fmt, body[i])]) for i in range(n)]
    with atomic_path(path) as tmp:
        with open(tmp, "w") as f:
            f.write("\n".join(lines) + "\n")


def _comment_value(pattern, line: str, current):
    """The value a comment line of `pattern` gives, else `current`."""
    m = pattern.match(line)
    return m.group(1) if m else current


def read(path) -> dict:
    """Read a measurement CSV; errors name the file, the line and the column.
    Returns a dict with 'pose', and where present 'joints' (N, n) [rad, m] with 'joint_units' (per
    column 'deg' or 'mm'), 'xyz_mm', 'measured_mm', 'orientation_deg' (N, 3)."""
    lines = read_text(path, "measurement file").split("\n")  # only \n ends a line (not VT or U+2028)
    header, rows, frame, convention = None, [], "same", None
    for no, line in enumerate(lines, 1):
        s = line.strip()
        # "# measured_frame: tracker", "#measured_frame:tracker", "# Measured_Frame: Tracker"; "# measured_orientation: XYZ"
        frame, convention = _comment_value(_FRAME, s, frame).lower(), _comment_value(_CONVENTION, s, convention)
        if not s or s.startswith("#"):
            continue
        fields = [t.strip() for t in s.split(",")]
        if header is None:
            header = fields
            if len(set(header)) != len(header):
                raise InputError(f"{path}: line {no}: duplicate column names in the header")
            hline = no
            continue
        if len(fields) != len(header):
            raise InputError(f"{path}: line {no}: {len(fields)} fields, the header has {len(header)}")
        rows.append((no, fields))
    if header is None:
        raise InputError(f"{path}: no header line")
    if not rows:
        raise InputError(f"{path}: no data lines after the header (line {hline})")
    idx = {c: i for i, c in enumerate(header)}
    known = {"pose", "temperature_C"} | set(XYZ) | set(MEAS) | set(ORI) | set(MEAS_ORI) | set(MEAS_QUAT) | set(STD) | \
        set(STD_XYZ) | set(STD_DEG) | set(STD_RXYZ)
    unknown = [c for c in header if c not in known and not _JOINT.fullmatch(c) and not _POINT.fullmatch(c)]
    if unknown:
        raise InputError(f"{path}: line {hline}: unknown column(s) {unknown} (expected pose, j1_deg.. (jK_mm for a "
                         "prismatic joint), x_mm,y_mm,z_mm, mx_mm,my_mm,mz_mm, m2x_mm.. (more points of the body), "
                         "mrx_deg,mry_deg,mrz_deg or mqw,mqx,mqy,mqz, std_mm (or std_x_mm..), std_deg (or std_rx_deg..), e1_deg,e2_deg,e3_deg)")
    jcols = ordered_joint_columns(header, f"{path}: line {hline}")

    def block(names):
        present = [c for c in names if c in idx]
        if not present:
            return None
        if len(present) != len(names):
            raise InputError(f"{path}: line {hline}: columns {names} must come together, found only {present}")
        out = np.empty((len(rows), len(names)))
        for r, (no, fields) in enumerate(rows):
            for k, c in enumerate(names):
                v = parse_number(fields[idx[c]], f"{path}: line {no}, column {c}: ")
                limit = MAX_ABS_DEG if c.endswith("_deg") else MAX_ABS_MM if c.endswith("_mm") else 1e3
                if not abs(v) <= limit:
                    raise InputError(f"{path}: line {no}, column {c}: {v:g} is outside the physical range +-{limit:g}")
                out[r, k] = v
        return out

    res = {"pose": [check_pose_id(f[idx["pose"]], f"{path}: line {no}") if "pose" in idx else str(r + 1)
                    for r, (no, f) in enumerate(rows)],
           "measured_frame": frame}
    for key, names in (("joints", jcols), ("xyz_mm", XYZ), ("measured_mm", MEAS), ("orientation_deg", ORI),
                       ("temperature_C", ["temperature_C"])):
        if names:
            b = block(names)
            if b is not None:
                res[key] = b
    if "joints" in res:
        res["joint_units"] = units_of(jcols)
        res["joints"] = to_si(res["joints"], res["joint_units"])
    read_body(res, header, block, convention, f"{path}: line {hline}")
    for key in ("xyz_mm", "measured_mm"):
        if key in res:
            big = np.abs(res[key]).max()
            if big < 5.0 and np.ptp(res[key], axis=0).max() < 5.0:
                raise InputError(f"{path}: {key[:-3]} columns look like metres (largest |value| {big:.3g}); "
                                 "elmcal measurement files are in millimetres")
    return res


def other_point_numbers(header, where: str) -> list:
    """The numbers 2..K of the more points of the body (m2x_mm..), each with its three columns."""
    found = {}
    for c in header:
        m = _POINT.fullmatch(c)
        if m:
            found.setdefault(int(m.group(1)), set()).add(m.group(2))
    ks = sorted(found)
    if ks and ks[-1] > MAX_BODY_POINTS:
        raise InputError(f"{where}: point m{ks[-1]}..: at most {MAX_BODY_POINTS} points of one body per pose")
    if ks and ks != list(range(2, len(ks) + 2)):
        raise InputError(f"{where}: points of the body numbered {ks}: expected m2.., m3.. without gaps "
                         "(point 1 is mx_mm,my_mm,mz_mm)")
    for k in ks:
        if found[k] != {"x", "y", "z"}:
            raise InputError(f"{where}: point {k} needs m{k}x_mm, m{k}y_mm and m{k}z_mm, found {sorted(found[k])}")
    return ks


def combined_std(per_axis) -> np.ndarray:
    """One standard deviation per pose from per-axis ones (N, 3): their RMS (the isotropic equivalent)."""
    return np.sqrt(np.mean(np.asarray(per_axis, float) ** 2, axis=1))


def check_quaternions(q, where: str) -> None:
    """Measured quaternions (w, x, y, z per row): each of norm 1 to 1 % (a rotation, not a scaled one)."""
    n = np.linalg.norm(q, axis=1)
    bad = ~(np.abs(n - 1.0) <= 0.01)
    if bad.any():
        raise InputError(f"{where}: mqw,mqx,mqy,mqz: a quaternion of norm {n[bad][0]:.4g} (data row "
                         f"{int(np.argmax(bad)) + 1}); a rotation's has norm 1")


def check_std(v, key: str, where: str) -> None:
    """Stated standard deviations (std_mm or std_deg, per pose): each > 0 and at most MAX_STD_MM / MAX_STD_DEG."""
    top = MAX_STD_MM if key == "std_mm" else MAX_STD_DEG
    bad = ~((v > 0) & (v <= top))
    if bad.any():
        raise InputError(f"{where}: a standard deviation must be > 0 and at most {top:g} "
                         f"{'mm' if key == 'std_mm' else 'deg'} (data row {int(np.argmax(bad)) + 1}: {v[bad][0]:g})")


def read_body(res: dict, header, block, convention, where: str) -> None:
    """The columns beyond point 1 into `res`: 'other_points_mm' (N, K-1, 3), the orientation
    (_read_orientation), 'std_mm' and 'std_deg' (N,; per axis given: their RMS). `header`: the column
    names there are; `block(names)`: their values (N, len(names)), None when none is there (a file's
    reader, or csv_import's column map)."""
    ks = other_point_numbers(header, where)
    if ks:
        if "measured_mm" not in res:
            raise InputError(f"{where}: more points of the body (m2x_mm..) need point 1 (mx_mm,my_mm,mz_mm)")
        res["other_points_mm"] = np.stack([block([f"m{k}x_mm", f"m{k}y_mm", f"m{k}z_mm"]) for k in ks], axis=1)
    oriented = _read_orientation(res, block, convention, where)
    for key, one, axes in (("std_mm", STD, STD_XYZ), ("std_deg", STD_DEG, STD_RXYZ)):
        a, b = block(one), block(axes)
        if a is not None and b is not None:
            raise InputError(f"{where}: give {one[0]} or {', '.join(axes)}, not both")
        v = a[:, 0] if a is not None else None if b is None else combined_std(b)
        if v is None:
            continue
        check_std(v, key, f"{where}: {one[0] if a is not None else axes[0] + '..'}")
        if key == "std_deg" and not oriented:
            raise InputError(f"{where}: {one[0]} without a measured orientation (mrx_deg.. or mqw..)")
        res[key] = v


def _read_orientation(res: dict, block, convention, where: str) -> bool:
    """The measured body's orientation into `res`, where the file gives one: 'measured_orientation_deg'
    with its 'orientation_convention', or 'measured_quaternion' (N, 4: w, x, y, z, normalised)."""
    from elmcal.data.rigid_body import CONVENTIONS

    ori, quat = block(MEAS_ORI), block(MEAS_QUAT)
    if ori is None and quat is None:
        return False
    if "measured_mm" not in res:
        raise InputError(f"{where}: a measured orientation ({'mrx_deg' if ori is not None else 'mqw'}..) needs the "
                         "measured point (mx_mm,my_mm,mz_mm)")
    if ori is not None and quat is not None:
        raise InputError(f"{where}: give the measured orientation once: mrx_deg.. or mqw.., not both")
    if quat is not None:
        check_quaternions(quat, where)
        res["measured_quaternion"] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
        return True
    if convention not in CONVENTIONS:
        raise InputError(f"{where}: a measured orientation (mrx_deg..) needs its Euler convention named in a comment "
                         f"line '# measured_orientation: XYZ' (one of {', '.join(CONVENTIONS)}), "
                         f"{'found ' + repr(convention) if convention else 'found none'}")
    res["measured_orientation_deg"], res["orientation_convention"] = ori, convention
    return True


def select_rows(data: dict, mask) -> dict:
    """The measurement dict restricted to the poses in mask (per-pose arrays and lists)."""
    mask = np.asarray(mask, bool)
    n = len(mask)
    out = {}
    for k, v in data.items():
        if isinstance(v, np.ndarray) and v.shape[:1] == (n,):
            out[k] = v[mask]
        elif isinstance(v, list) and len(v) == n:
            out[k] = [x for x, m in zip(v, mask) if m]
        else:
            out[k] = v
    return out


def require(data: dict, key: str, path: str, why: str):
    if key not in data:
        cols = {"joints": "j1_deg..", "xyz_mm": "x_mm,y_mm,z_mm", "measured_mm": "mx_mm,my_mm,mz_mm"}[key]
        raise InputError(f"{path}: no {cols} columns, which {why} needs")
    return data[key]


#: The commands CSV (elmcal compensate): one row per target, in order.
COMMAND_COLUMNS = ["pose", "status"]


def write_commands(path, *, pose, status, joints, joint_units, xyz_mm, orientation_deg, outside=None, comments=()):
    """The commands CSV of `elmcal compensate`: pose, status, the joints (SI in `joints`, written in
    `joint_units`: j1_deg.., jK_mm for a prismatic joint), x_mm, y_mm, z_mm,
    e1_deg, e2_deg, e3_deg (the nominal controller's commanded TCP pose), and with `outside` (one
    string per target) its last column: the calibration's parts that fell back there. Every target has
    its row; a status that carries no executable joints (not_converged, unreachable, invalid_input)
    leaves the joint, pose and outside fields empty -- as elmcal-controller writes them."""
    from elmcal.core import CompStatus, executable

    Q = to_file_units(np.atleast_2d(np.asarray(joints, float)), joint_units)
    n, dof = Q.shape
    cols = COMMAND_COLUMNS + joint_columns(joint_units) + XYZ + ORI + ([] if outside is None else ["outside"])
    lines = [f"# {c}" for c in comments] + [",".join(cols)]
    for i in range(n):
        ok = executable(getattr(CompStatus, status[i]))
        vals = list(Q[i]) + list(xyz_mm[i]) + list(orientation_deg[i])
        lines.append(",".join([check_pose_id(pose[i], f"{path}: target {i + 1}"), status[i]]
                              + [f"{v:.6f}" if ok else "" for v in vals]
                              + ([] if outside is None else [outside[i] if ok else ""])))
    with atomic_path(path) as tmp:
        with open(tmp, "w") as f:
            f.write("\n".join(lines) + "\n")


def read_commands(path) -> dict:
    """The commands CSV back: pose, status (lists), joints [rad, m] with joint_units, xyz_mm,
    orientation_deg (NaN rows where the status carries no joints), and "outside" (a list of strings)
    where the file has it."""
    rows = [ln for ln in read_text(path, "commands file").split("\n") if ln.strip() and not ln.startswith("#")]
    if not rows:
        raise InputError(f"{path}: no header line")
    head = rows[0].split(",")
    if head[:2] != COMMAND_COLUMNS:
        raise InputError(f"{path}: not a commands CSV (the header starts with {head[:2]}, expected {COMMAND_COLUMNS})")
    jc = [c for c in head if _JOINT.fullmatch(c)]
    text = [i for i, c in enumerate(head) if c == "outside"]  # the one text column beside pose and status
    numeric = [i for i in range(2, len(head)) if i not in text]
    pose, status, vals, outside = [], [], [], []
    for no, ln in enumerate(rows[1:], 2):
        f = ln.split(",")
        if len(f) != len(head):
            raise InputError(f"{path}: line {no}: {len(f)} fields, the header has {len(head)}")
        pose.append(f[0])
        status.append(f[1])
        outside.extend(f[i] for i in text)
        vals.append([parse_number(f[i], f"{path}: line {no}") if f[i] else np.nan for i in numeric])
    V = np.asarray(vals, float).reshape(len(pose), len(numeric))
    k = len(jc)
    units = units_of(jc)
    out = {"pose": pose, "status": status, "joints": to_si(V[:, :k], units),
           "joint_units": units, "xyz_mm": V[:, k:k + 3], "orientation_deg": V[:, k + 3:k + 6]}
    if text:
        out["outside"] = outside
    return out
