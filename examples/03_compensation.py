"""03: close the loop on the realistic twin: identify, compensate, measure again."""
import os
import tempfile

import numpy as np

import elmcal
from elmcal.control import cell as cells
from elmcal.control import compensation
from elmcal.twin import validation
from elmcal.twin import Twin

robot = elmcal.load_robot("ns12-185")
cell = cells.Cell(robot)                                   # uframe 30 deg, cnfg W, orientation (0, 90, 0)
twin = Twin.from_preset("realistic", robot, seed=1)
model = os.path.join(tempfile.mkdtemp(), "model.json")
report = validation.krypton_validate(cell, twin, model)         # 150 programmed, ~110 measured, 50 validated
print(f"pre {report['pre']['mean_mm']:.3f} mm -> post {report['post']['mean_mm']:.3f} mm (closed loop)")
assert report["post"]["mean_mm"] * 20 < report["pre"]["mean_mm"]

comp = compensation.compensator(model, cell, max_correction_mm=10, policy="skip")
out = compensation.compensate(comp, np.array([[1100.0, 0.0, 900.0]]))
print("command", out["xyz_mm"].round(3), "joints", np.degrees(out["joints"]).round(3), "status",
      compensation.status_counts(out["status"]))
