"""What a measurement of a rigid body gives beyond one point, as the calibration uses it.

Several points per pose (markers of one body on the tool) and a 6-D pose (a point and the body's
orientation, e.g. a laser tracker's 6-D probe) are one concept for the fit: K points of a rigid body
on the tip link, each with its own offset found by the registration (``elmcal::calibrate`` takes
N x 3K). An orientation enters as three more points at a lever L along the measured body's axes:
an angular error dtheta moves them by L dtheta, so L = sigma_position / sigma_angle weighs the
orientation residual against the position residual as their stated uncertainties say.

Euler conventions of the measured orientation (angles a, b, c in degrees, as the file's columns
``mrx_deg, mry_deg, mrz_deg`` give them):
- ``XYZ``: intrinsic, R = Rx(a) Ry(b) Rz(c) (Leica trackers, the IPA files);
- ``xyz``: extrinsic (roll, pitch, yaw), R = Rz(c) Ry(b) Rx(a);
- ``ZYZ``: intrinsic, R = Rz(a) Ry(b) Rz(c) (Comau POS).
Or as a unit quaternion ``mqw, mqx, mqy, mqz`` (motion-capture rigid bodies), no convention needed.
"""
from __future__ import annotations

import numpy as np

from elmcal.core import InputError

CONVENTIONS = ("XYZ", "xyz", "ZYZ")
#: What a 6-D measurement is assumed to be worth when its file states no uncertainty: a laser
#: tracker with a 6-D probe (Leica AT960 with T-Mac: about 15 um + 6 um/m and 0.01 deg).
DEFAULT_POINT_STD_MM = 0.05
DEFAULT_ORIENTATION_STD_DEG = 0.01


def _rot(axis: int, a):
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R[..., axis, axis] = 1.0
    R[..., i, i], R[..., i, j], R[..., j, i], R[..., j, j] = c, -s, s, c
    return R


def euler_matrices(angles_deg, convention: str) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of Euler angles (N, 3) [deg] in a named convention (CONVENTIONS)."""
    a = np.radians(np.atleast_2d(np.asarray(angles_deg, float)))
    if a.shape[1:] != (3,):
        raise InputError(f"orientation: expected three angles per pose, got {a.shape[1:]}")
    if convention == "XYZ":
        return _rot(0, a[:, 0]) @ _rot(1, a[:, 1]) @ _rot(2, a[:, 2])
    if convention == "xyz":
        return _rot(2, a[:, 2]) @ _rot(1, a[:, 1]) @ _rot(0, a[:, 0])
    if convention == "ZYZ":
        return _rot(2, a[:, 0]) @ _rot(1, a[:, 1]) @ _rot(2, a[:, 2])
    raise InputError(f"orientation: unknown Euler convention '{convention}' (known: {', '.join(CONVENTIONS)})")


def quaternion_matrices(q_wxyz) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of unit quaternions (N, 4) in the order w, x, y, z."""
    q = np.atleast_2d(np.asarray(q_wxyz, float))
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], 1)


def measured_rotations(data: dict) -> np.ndarray | None:
    """The measured body's orientations (N, 3, 3) a measurement dict gives (its Euler angles in their
    convention, or its quaternions), else None."""
    if data.get("measured_quaternion") is not None:
        return quaternion_matrices(data["measured_quaternion"])
    if data.get("measured_orientation_deg") is not None:
        return euler_matrices(data["measured_orientation_deg"], data["orientation_convention"])
    return None


def orientation_points(P_mm, R, lever_mm: float) -> np.ndarray:
    """The three points (N, 9) [mm] at `lever_mm` along the axes of the measured orientations R
    (N, 3, 3) from the measured points P (N, 3): what a 6-D measurement adds to the fit."""
    if not (np.isfinite(lever_mm) and lever_mm > 0):
        raise InputError(f"orientation: the lever must be finite and > 0, got {lever_mm}")
    P = np.asarray(P_mm, float)
    return np.concatenate([P + lever_mm * R[:, :, a] for a in range(3)], axis=1)


def lever_mm(point_std_mm: float, orientation_std_deg: float) -> float:
    """The lever that weighs an orientation as its uncertainty says: sigma_position / sigma_angle."""
    if not (point_std_mm > 0 and orientation_std_deg > 0 and np.isfinite(point_std_mm) and np.isfinite(orientation_std_deg)):
        raise InputError("orientation: the stated uncertainties must be finite and > 0 "
                         f"(point {point_std_mm} mm, orientation {orientation_std_deg} deg)")
    return float(point_std_mm / np.radians(orientation_std_deg))


def fit_inputs(data: dict, use_orientation: bool = True, point_std_mm: float | None = None,
               orientation_std_deg: float | None = None) -> dict:
    """What a measurement dict (measurements.read) gives the fit: 'points_mm' (N, 3K: point 1, the
    other points of the body, then with an orientation its three points), 'pose_std_mm' (N, or None:
    all alike), and what was used, in words ('used'), and the orientation's 'lever_mm' (or None)."""
    P = np.asarray(data["measured_mm"], float)
    blocks, used = [P], ["point 1"]
    other = data.get("other_points_mm")
    if other is not None and other.shape[1]:
        blocks.append(other.reshape(len(P), -1))
        used.append(f"{other.shape[1]} more point(s) of the body")
    std = data.get("std_mm")
    lever = None
    R = measured_rotations(data) if use_orientation else None
    if R is not None:
        s_p = point_std_mm if point_std_mm is not None else (float(np.median(std)) if std is not None else DEFAULT_POINT_STD_MM)
        s_a = orientation_std_deg if orientation_std_deg is not None else (
            float(np.median(data["std_deg"])) if data.get("std_deg") is not None else DEFAULT_ORIENTATION_STD_DEG)
        lever = lever_mm(s_p, s_a)
        blocks.append(orientation_points(P, R, lever))
        form = "quaternion" if data.get("measured_quaternion") is not None else f"{data['orientation_convention']} Euler"
        used.append(f"the orientation ({form}; lever {lever:.4g} mm = {s_p:g} mm / {s_a:g} deg)")
    if std is not None:
        used.append("per-pose standard deviations")
    return {"points_mm": np.hstack(blocks), "pose_std_mm": None if std is None else np.asarray(std, float),
            "used": used, "lever_mm": lever}


def tool_rotation(p_tip_m, other_points_m) -> np.ndarray | None:
    """The rotation of the measured body on the tip link (3, 3) that an orientation's three points
    give (columns: its axes), or None when the calibration's last three other points are not such a triad."""
    pts = np.asarray(other_points_m, float)
    if pts.ndim != 2 or len(pts) < 3:
        return None
    D = (pts[-3:] - np.asarray(p_tip_m, float)).T  # columns: lever x the body's axes
    L = np.linalg.norm(D, axis=0)
    if L.min() <= 0 or np.abs(D.T @ D / np.outer(L, L) - np.eye(3)).max() > 1e-2 or np.ptp(L) > 1e-2 * L.mean():
        return None
    return mean_rotation((D / L)[None])


def mean_rotation(R) -> np.ndarray:
    """The rotation nearest the mean of rotations R (N, 3, 3) (chordal L2 mean: SVD of their sum)."""
    U, _, Vt = np.linalg.svd(np.sum(R, axis=0))
    return U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt


def angle_deg(Ra, Rb) -> np.ndarray:
    """The angle [deg] of the rotation between Ra and Rb (N, 3, 3 each)."""
    c = (np.einsum("nij,nij->n", Ra, Rb) - 1.0) / 2.0  # trace(Ra^T Rb)
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))
