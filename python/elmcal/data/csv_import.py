"""Measurements in another table layout, converted to the measurement CSV by a column map
(`elmcal convert --from csv IN -o OUT --columns SPEC`).

SPEC is a comma-separated list of ``COLUMN=EXPR``: COLUMN an elmcal column (``j1_deg`` ..
``jN_deg``, ``jK_mm`` for a prismatic joint K (``j1_mm=lift:m``), ``x_mm y_mm z_mm``, ``e1_deg e2_deg e3_deg``, ``mx_mm my_mm mz_mm``,
``temperature_C``, ``pose``), EXPR a source column or the sum or difference of two
(``mx_mm=x_t+x_dif``), each term with an optional unit after a colon (``j1_deg=q1:rad``,
``mx_mm=x_t:m+x_dif:mm``; angles ``deg`` ``rad``, lengths ``mm`` ``m`` ``um``; default the
target's own). Source columns are named by their header text, or by their 1-based position as
``#3`` (a name holding ``+``, ``-``, ``,`` or ``:`` must be given so).
The source's separator (``,`` ``;`` tab) and decimal commas are detected from its header and
first data line; ``#`` lines are comments."""
from __future__ import annotations

import re

import numpy as np

from elmcal.data import measurements as M
from elmcal.core import InputError
from elmcal.io import excerpt, parse_number, read_text

#: unit -> (kind, factor to the elmcal unit)
UNITS = {"deg": ("angle", 1.0), "rad": ("angle", 180.0 / np.pi), "mm": ("length", 1.0), "m": ("length", 1000.0),
         "um": ("length", 1e-3)}
_TARGET = re.compile(r"(j[1-9][0-9]?_deg|j[1-9][0-9]?_mm|[xyz]_mm|m[xyz]_mm|m[1-9][0-9]?[xyz]_mm|e[123]_deg|mr[xyz]_deg|mq[wxyz]|"
                     r"std_mm|std_[xyz]_mm|std_deg|std_r[xyz]_deg|temperature_C|pose)")


def parse_spec(spec: str) -> dict:
    """{target: [(source, weight +1|-1, unit factor), ...]} from a SPEC; errors name the item."""
    out = {}
    for item in (s for s in spec.split(",") if s.strip()):
        if "=" not in item:
            raise InputError(f"--columns: '{excerpt(item)}' is not COLUMN=SOURCE (e.g. j1_deg=q1:rad)")
        target, expr = (s.strip() for s in item.split("=", 1))
        if not _TARGET.fullmatch(target):
            raise InputError(f"--columns: '{excerpt(target)}' is not an elmcal column (j1_deg.. or jK_mm, x_mm y_mm z_mm, "
                             "e1_deg.., mx_mm my_mm mz_mm, m2x_mm.., mrx_deg.. or mqw.., std_mm (std_x_mm..), std_deg "
                             "(std_rx_deg..), temperature_C, pose)")
        if target in out:
            raise InputError(f"--columns: {target} is given twice")
        kind = "angle" if target.endswith("_deg") else "length" if target.endswith("_mm") else None
        parts = re.split(r"([+-])", expr)  # name[:unit] (+|- name[:unit])...
        if parts[0].strip() == "" and len(parts) > 1:  # a leading sign
            parts = parts[1:]
        else:
            parts = ["+"] + parts
        terms = []
        for sign, term in zip(parts[0::2], parts[1::2]):
            name, _, unit = (t.strip() for t in term.partition(":"))
            if not name:
                raise InputError(f"--columns: {target}: a term without a source column in '{excerpt(expr)}'")
            if unit and unit not in UNITS:
                raise InputError(f"--columns: {target}: unknown unit '{excerpt(unit)}' (known: {', '.join(UNITS)})")
            if unit and UNITS[unit][0] != kind:
                raise InputError(f"--columns: {target}: '{unit}' is not a unit of "
                                 f"{'an ' + kind if kind else 'a unit-less column'}")
            terms.append((name, 1.0 if sign == "+" else -1.0, UNITS[unit][1] if unit else 1.0))
        if target == "pose" and (len(terms) != 1 or terms[0][1] < 0):
            raise InputError("--columns: pose takes one source column")
        out[target] = terms
    if not out:
        raise InputError("--columns: empty (give e.g. j1_deg=q1,...,mx_mm=X,my_mm=Y,mz_mm=Z)")
    return out


def _layout(header: str, first: str):
    """(separator, decimal comma?) of a table from its header and first data line."""
    for sep in (";", "\t", ","):
        if sep in header:
            break
    else:
        sep = ","
    comma = sep != "," and any(re.fullmatch(r"\s*[+-]?\d+,\d+([eE][+-]?\d+)?\s*", f) for f in first.split(sep))
    return sep, comma


def read_table(path, spec: dict, orientation_convention=None) -> dict:
    """The mapped columns of a table as a measurement dict (elmcal units), grouped as
    measurements.read groups a file's (a measured orientation in `orientation_convention`)."""
    lines = [ln for ln in read_text(path, "table").split("\n") if ln.strip() and not ln.lstrip().startswith("#")]
    if len(lines) < 2:
        raise InputError(f"{path}: no data lines after the header")
    sep, comma = _layout(lines[0], lines[1])
    head = [h.strip().strip('"') for h in lines[0].split(sep)]
    index = {h: k for k, h in enumerate(head)}
    count = {h: head.count(h) for h in head}

    def col(name, target):
        if re.fullmatch(r"#\d+", name):
            k = int(name[1:]) - 1
            if not 0 <= k < len(head):
                raise InputError(f"{path}: --columns {target}: column {name} does not exist ({len(head)} columns)")
            return k
        if name not in index:
            raise InputError(f"{path}: --columns {target}: no column '{excerpt(name)}' in the header "
                             f"({', '.join(excerpt(h, 20) for h in head[:12])}{' ...' if len(head) > 12 else ''})")
        if count[name] > 1:  # which one is meant? (the last one was taken silently)
            at = [f"#{k + 1}" for k, h in enumerate(head) if h == name]
            raise InputError(f"{path}: --columns {target}: the header names '{excerpt(name)}' {count[name]} times "
                             f"(columns {', '.join(at)}): name the one meant by its position, e.g. {target}={at[0]}")
        return index[name]

    cols = {t: [(col(n, t), w * f) for n, w, f in terms] for t, terms in spec.items()}
    n = len(lines) - 1
    vals = {t: np.empty(n) for t in cols if t != "pose"}
    pose = []
    for no, ln in enumerate(lines[1:], 2):
        fields = ln.rstrip("\r").split(sep)
        if len(fields) != len(head):
            raise InputError(f"{path}: line {no}: {len(fields)} fields, the header has {len(head)}")
        for t, terms in cols.items():
            if t == "pose":
                pose.append(M.check_pose_id(fields[terms[0][0]].strip().strip('"'), f"{path}: line {no}"))
                continue
            v = 0.0
            for k, w in terms:
                tok = fields[k].strip().strip('"')
                v += w * parse_number(tok.replace(",", ".") if comma else tok, f"{path}: line {no}, column "
                                      f"'{excerpt(head[k], 30)}': ")
            vals[t][no - 2] = v
    out = {"pose": pose or None}
    joints = M.ordered_joint_columns(vals, "--columns")
    if joints:
        out["joint_units"] = M.units_of(joints)
        out["joints"] = M.to_si(np.column_stack([vals[t] for t in joints]), out["joint_units"])

    def block(names):  # a group of mapped columns, all of them or none
        got = [t for t in names if t in vals]
        if got and len(got) != len(names):
            raise InputError(f"--columns: {', '.join(names)} come together, got only {', '.join(got)}")
        return np.column_stack([vals[t] for t in names]) if got else None

    for key, names in (("xyz_mm", M.XYZ), ("measured_mm", M.MEAS), ("orientation_deg", M.ORI)):
        b = block(names)
        if b is not None:
            out[key] = b
    out["temperature_C"] = vals.get("temperature_C")
    M.read_body(out, list(vals), block, orientation_convention, "--columns")
    return out


def convert(path, out_path, spec_text: str, measured_frame=None, orientation_convention=None) -> tuple[int, str]:
    """Write a table as a measurement CSV by a column map. measured_frame: "tracker" (the measured
    points need a registration: elmcal calibrate) or "user" (the commanded points' frame); None: user
    when the map gives the commanded x_mm..z_mm, else tracker. A measured orientation (mrx_deg..)
    needs its Euler convention (rigid_body.CONVENTIONS). Returns (poses, measured frame)."""
    from elmcal.data.rigid_body import CONVENTIONS

    spec = parse_spec(spec_text)
    if any(t in spec for t in M.MEAS_ORI) and orientation_convention not in CONVENTIONS:
        raise InputError("--columns: a measured orientation (mrx_deg..) needs --orientation-convention "
                         f"({', '.join(CONVENTIONS)})")
    d = read_table(path, spec, orientation_convention)
    if d.get("measured_mm") is None:
        raise InputError("--columns: the measured point mx_mm, my_mm, mz_mm is needed")
    if d.get("joints") is None and d.get("xyz_mm") is None:
        raise InputError("--columns: give the joints (j1_deg..) or the commanded point (x_mm, y_mm, z_mm)")
    frame = measured_frame or ("user" if d.get("xyz_mm") is not None else "tracker")
    if frame not in ("tracker", "user"):
        raise InputError(f"--measured-frame: '{frame}': expected tracker or user")
    comments = [f"converted from {path} with --columns {spec_text}"]
    if frame == "tracker":
        comments.append("measured_frame: tracker")
    M.write(out_path, joints=d.get("joints"), joint_units=d.get("joint_units"), xyz_mm=d.get("xyz_mm"), measured_mm=d["measured_mm"],
            orientation_deg=d.get("orientation_deg"), pose=d.get("pose"), temperature_C=d.get("temperature_C"),
            comments=comments, other_points_mm=d.get("other_points_mm"),
            measured_orientation_deg=d.get("measured_orientation_deg"), orientation_convention=orientation_convention,
            std_mm=d.get("std_mm"), std_deg=d.get("std_deg"), measured_quaternion=d.get("measured_quaternion"))
    return len(d["measured_mm"]), frame
