"""01: the NS 12-1.85, the thesis's point 1: FK, IK in every branch, numerical IK."""
import numpy as np

import elmcal
from elmcal.control import comau

robot = elmcal.load_robot("ns12-185")
uf = comau.pos_to_transform(*comau.THESIS_UFRAME)              # $UFRAME = POS(0,0,0,0,0,30,'')
q = np.radians([-29.154, 19.128, -119.231, 1.132, -48.365, -0.752])
T = robot.fk(q)
pos = comau.transform_to_pos(np.linalg.inv(uf) @ T)
print("POS", np.round(pos, 3))                                  # (1354, -18, 764, 0, 90, 0)
assert np.allclose(pos[:3], [1354, -18, 764], atol=0.02)

ik = elmcal.AnalyticIK(robot)
q_w, status = ik.solve(T, "W")
assert status == elmcal.IkStatus.ok and np.allclose(q_w, q, atol=1e-9)
print("cnfg", ik.config_of(q), "valid branches", sum(s.is_valid for s in ik.solve_all(T)))

res = elmcal.NumericIK(robot).solve(T, np.zeros(6))
assert res.status == elmcal.IkStatus.ok and res.position_error_m < 1e-7
print("numerical IK from zero:", np.degrees(res.q).round(3), "starts", res.starts)
