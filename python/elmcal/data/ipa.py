"""Adapter for the IPA UR10 laser-tracker data set (Landgraf et al., IEEE CASE 2021;
MIT licence): ';' separated, decimal commas, CRLF. Commanded T-Mac pose (Goal x, y, z
[m], roll, pitch, yaw [rad]) in the robot's base_link frame, six UR joints [rad],
temperature [deg C], measured T-Mac position [mm] and orientation [deg] in the
tracker frame (Euler XYZ, intrinsic: R = Rx Ry Rz, checked on Series A: the rotation between
successive poses agrees with the nominal UR10's to 0.05 deg on average, other conventions by 8 deg),
in Series B with the standard deviation of each (measurement_std_x .. _rz)."""
from __future__ import annotations

import numpy as np

from elmcal.control import comau
from elmcal import rpy_to_matrix
from elmcal.data import measurements as M
from elmcal.core import InputError
from elmcal.io import read_text

JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
          "wrist_3_joint"]
REQUIRED = ["Timestamp", "Goal x", "Goal y", "Goal z", "Goal roll", "Goal pitch", "Goal yaw", *JOINTS,
            "measurement_x", "measurement_y", "measurement_z"]


def read(path) -> dict:
    """The raw columns of an IPA measurement file as float arrays (decimal commas)."""
    lines = [ln for ln in read_text(path, "IPA file").split("\n") if ln.strip()]
    if not lines:
        raise InputError(f"{path}: empty file")
    head = [h.strip() for h in lines[0].split(";")]
    missing = [c for c in REQUIRED if c not in head]
    if missing:
        raise InputError(f"{path}: not an IPA measurement file: missing column(s) {missing}")
    data = np.empty((len(lines) - 1, len(head)))
    for no, ln in enumerate(lines[1:], 2):
        f = ln.split(";")
        if len(f) != len(head):
            raise InputError(f"{path}: line {no}: {len(f)} fields, the header has {len(head)}")
        for k, tok in enumerate(f):
            try:
                v = float(tok.strip().replace(",", "."))
            except ValueError:
                raise InputError(f"{path}: line {no}, column '{head[k]}': '{tok}' is not a number") from None
            if not np.isfinite(v) and head[k] in REQUIRED:
                raise InputError(f"{path}: line {no}, column '{head[k]}': '{tok}' is not finite")
            data[no - 2, k] = v
    if len(data) == 0:
        raise InputError(f"{path}: no data lines after the header: nothing to convert")
    return {h: data[:, k] for k, h in enumerate(head)}


#: The two series of the data set, as laid out in its folder.
SERIES = {"A": "Series_A/measurements_grid.csv", "B": "Series_B/measurements_joint_configurations.csv"}


def load(path) -> dict:
    """An IPA file as the measurement dict `elmcal.data.measurements.read` returns: joints [deg],
    commanded T-Mac point [mm] and orientation (ZYZ deg) in base_link, measured point [mm] in the
    tracker frame (frame "tracker": register before comparing), temperature, pose ids."""
    d = read(path)
    n = len(d["Timestamp"])
    ori = np.empty((n, 3))
    for i in range(n):
        T = np.eye(4)
        T[:3, :3] = rpy_to_matrix(d["Goal roll"][i], d["Goal pitch"][i], d["Goal yaw"][i])
        ori[i] = comau.transform_to_pos(T)[3:]
    out = {"joints": np.column_stack([d[j] for j in JOINTS]), "joint_units": ["deg"] * len(JOINTS),
           "xyz_mm": np.column_stack([d["Goal x"], d["Goal y"], d["Goal z"]]) * 1000.0, "orientation_deg": ori,
           "measured_mm": np.column_stack([d["measurement_x"], d["measurement_y"], d["measurement_z"]]),
           "pose": np.array([f"{int(t)}" if t == int(t) else f"{t:.6g}" for t in d["Timestamp"]]),
           "frame": "tracker"}
    if "measurement_temperature" in d:
        out["temperature_C"] = d["measurement_temperature"]
    rot = ["measurement_rx", "measurement_ry", "measurement_rz"]
    if all(c in d for c in rot) and all(np.isfinite(d[c]).all() for c in rot):
        out["measured_orientation_deg"] = np.column_stack([d[c] for c in rot])
        out["orientation_convention"] = "XYZ"
    for key, cols in (("std_mm", ["measurement_std_x", "measurement_std_y", "measurement_std_z"]),
                      ("std_deg", ["measurement_std_rx", "measurement_std_ry", "measurement_std_rz"])):
        if all(c in d for c in cols) and (key == "std_mm" or "measured_orientation_deg" in out):
            v = M.combined_std(np.column_stack([d[c] for c in cols]))
            if np.isfinite(v).all() and (v > 0).all():
                out[key] = v
    return out


def convert(path, out):
    """Write an IPA file as an elmcal measurement CSV (`load`); returns the number of poses."""
    d = load(path)
    M.write(out, joints=d["joints"], xyz_mm=d["xyz_mm"], orientation_deg=d["orientation_deg"],
            measured_mm=d["measured_mm"], temperature_C=d.get("temperature_C"), pose=d["pose"],
            measured_orientation_deg=d.get("measured_orientation_deg"),
            orientation_convention=d.get("orientation_convention"), std_mm=d.get("std_mm"), std_deg=d.get("std_deg"),
            comments=[f"converted from IPA file {path} (Landgraf et al., IEEE CASE 2021, MIT licence)",
                      "frames: x_mm,y_mm,z_mm and e*_deg commanded T-Mac pose in base_link; "
                      "mx_mm,my_mm,mz_mm (and mr*_deg) measured in the TRACKER frame: register before comparing",
                      "measured_frame: tracker"])
    return len(d["pose"])
