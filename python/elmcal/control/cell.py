"""A robot in its cell: the user frame targets and measurements live in, the arm configuration,
the TCP orientation, the measurement volume, and the nominal IK of a cell's poses. Positions in
files and reports are mm in the user frame."""
from __future__ import annotations

import numpy as np

from elmcal import AnalyticIK, IkStatus, InputError, core
from elmcal.control import comau
from elmcal.progress import notify

#: Default measurement volume [mm] in the user frame: the thesis's box.
THESIS_BOX = (800.0, 1400.0, -600.0, 399.0, 312.0, 1311.0)
THESIS_ORIENTATION = (0.0, 90.0, 0.0)


def sample_targets(n: int, box_mm=THESIS_BOX, rng=None) -> np.ndarray:
    """n positions [mm] uniform in the box (x0, x1, y0, y1, z0, z1)."""
    rng = rng if rng is not None else np.random.default_rng(0)
    b = np.asarray(box_mm, float)
    if b.shape != (6,) or np.any(b[1::2] <= b[0::2]):
        raise InputError(f"box: expected x0,x1,y0,y1,z0,z1 with each max > min, got {list(b)}")
    return rng.uniform(b[0::2], b[1::2], size=(n, 3))


def pose_matrices(xyz_mm, orientation_deg=THESIS_ORIENTATION) -> np.ndarray:
    """(N, 4, 4) TCP poses [m] from positions [mm] and one ZYZ orientation [deg]."""
    xyz = np.atleast_2d(np.asarray(xyz_mm, float))
    T = np.repeat(comau.pos_to_transform(0, 0, 0, *orientation_deg)[None], len(xyz), axis=0)
    T[:, :3, 3] = xyz / 1000.0
    return T


#: The cell a shipped robot is simulated in when the user gives none: user frame (POS),
#: configuration, TCP orientation (ZYZ deg), measurement volume [mm] in the user frame,
#: twin preset and the joints [deg] that seed a numerical IK.
CELL_DEFAULTS = {
    "ns12-185": {"uframe": comau.THESIS_UFRAME, "cnfg": "W", "orientation": THESIS_ORIENTATION,
                 "box": THESIS_BOX, "twin": "realistic", "home_deg": None},
    "ur10": {"uframe": (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), "cnfg": "", "orientation": (0.0, 180.0, 0.0),
             "box": (-500.0, 500.0, 400.0, 900.0, 100.0, 700.0), "twin": "ur10",
             "home_deg": (90.0, -90.0, 90.0, -90.0, -90.0, 0.0)},
    "wam7": {"uframe": (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), "cnfg": "", "orientation": (0.0, 180.0, 0.0),
             "box": (350.0, 700.0, -350.0, 350.0, 50.0, 500.0), "twin": "wam7",
             "home_deg": (0.0, 45.0, 0.0, 90.0, 0.0, 45.0, 0.0)},
}


def cell_defaults(robot_name: str) -> dict:
    """CELL_DEFAULTS of a shipped robot; for any other robot the identity user frame, a
    downward TCP and no box or twin (the user gives them)."""
    return CELL_DEFAULTS.get(robot_name, {"uframe": (0.0,) * 6, "cnfg": "", "orientation": (0.0, 180.0, 0.0),
                                          "box": None, "twin": None, "home_deg": None})


class Cell:
    """A robot in its cell: model, user frame (where targets and measurements
    live) and the arm configuration used for IK. Arms without a closed-form IK
    (e.g. the UR family, a user's URDF) get KDL's numerical IK, each pose seeded by
    the last solution (from `home_deg` for the first): not real-time, fine for planning."""

    def __init__(self, robot, uframe=comau.THESIS_UFRAME, cnfg="W", orientation_deg=THESIS_ORIENTATION,
                 home_deg=None):
        from elmcal import KinematicsError, NumericIK

        self.robot = robot
        self.uframe = comau.pos_to_transform(*uframe) if uframe is not None else np.eye(4)
        self.cnfg = cnfg
        self.orientation = tuple(orientation_deg)
        try:
            self.ik, self.nik = AnalyticIK(robot), None
        except KinematicsError:
            self.ik, self.nik = None, NumericIK(robot)
        self.home = np.radians(home_deg) if home_deg is not None else np.zeros(robot.dof)
        self.revolute = np.array([robot.joint(i).type != core.JointType.prismatic for i in range(robot.dof)])

    def joints_for(self, xyz_mm, progress=None):
        """Nominal IK of positions [mm] in the user frame -> (Q [rad], reachable mask).
        The numeric IK (robots without a closed form) reports progress every 500 poses."""
        T = self.uframe @ pose_matrices(xyz_mm, self.orientation)
        if self.ik is not None:
            Q, st = self.ik.solve(T, self.cnfg)
            return Q, st == int(IkStatus.ok)
        Q, ok, seed = np.zeros((len(T), self.robot.dof)), np.zeros(len(T), bool), self.home
        for i, Ti in enumerate(T):
            if i % 500 == 0:
                notify(progress, f"IK of {len(T)} poses", 0.9 * i / len(T))
            r = self.nik.solve(Ti, seed)
            if r.status != IkStatus.ok and not np.array_equal(seed, self.home):
                r = self.nik.solve(Ti, self.home)
            if r.status == IkStatus.ok:
                # revolute joints at the turn nearest the home configuration: the same pose gets the
                # same joints whatever the order of the poses (a learned model's domain depends on it)
                q = np.asarray(r.q, float)
                turn = np.round((self.home - q) / (2 * np.pi)) * 2 * np.pi
                q2 = np.where(self.revolute, q + turn, q)
                if self.robot.within_limits(q2):
                    q = q2
                Q[i], ok[i] = q, True
                seed = q
        return Q, ok

    def to_uframe_mm(self, p_world_m):
        p = np.atleast_2d(p_world_m)
        Tinv = np.linalg.inv(self.uframe)
        return (p @ Tinv[:3, :3].T + Tinv[:3, 3]) * 1000.0


def calibration_cell(cell: Cell):
    """The C++ CalibrationCell of a Cell: targets and measurements in its user frame."""
    c = core.CalibrationCell()
    c.targets_in_measurement_frame = False
    c.T_base_uframe = np.linalg.inv(cell.robot.T_world_base) @ cell.uframe
    c.cnfg = cell.cnfg
    c.orientation_zyz_deg = np.asarray(cell.orientation, float)
    return c




def cell_of(robot_arg, uframe=None, cnfg=None, orientation=None, box="unused"):
    """The cell of a command line: the robot (preset name or URDF path) with the options given and
    the robot's defaults for the rest. Returns (Cell, box or None, default twin or None)."""
    from elmcal import load_robot

    robot = load_robot(robot_arg)
    d = cell_defaults(robot_arg)  # a preset name; a URDF path gets the generic defaults
    uframe = d["uframe"] if uframe is None else uframe
    cnfg = d["cnfg"] if cnfg is None else cnfg
    orientation = d["orientation"] if orientation is None else orientation
    if box is None:
        box = d["box"]
        if box is None:
            raise InputError(f"robot '{robot.name}' has no default measurement volume: give --box X0,X1,Y0,Y1,Z0,Z1 [mm]")
    return Cell(robot, uframe, cnfg, orientation, d["home_deg"]), (None if box == "unused" else box), d["twin"]
