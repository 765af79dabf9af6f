"""The thesis's COMAU NS 12-1.85 set-up: Appendix A joint/position pairs and
their reproduction by elmcal's kinematics."""
from __future__ import annotations

import csv
from importlib import resources

import numpy as np

from . import AnalyticIK, IkStatus, load_robot
from . import comau

ROBOT = "ns12-185"


def appendix_a() -> list[dict]:
    """Rows of ``data/thesis_appendix_a.csv``: point, joints [deg], POS [mm, deg], cnfg."""
    text = (resources.files("elmcal") / "data" / "thesis_appendix_a.csv").read_text()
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
