"""04: calibrate a UR10 from laser-tracker data (IPA Series B) and re-register it."""
import os
import sys
import tempfile

import numpy as np

import elmcal
from elmcal import calibration as C
from elmcal.data import ipa
from elmcal.data import measurements as M

data = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "data",
                    "ipa_ur10_landgraf2021", "Series_B", "measurements_joint_configurations.csv")
if not os.path.exists(data):
    print(f"IPA data not found at {data}; nothing to do")
    sys.exit(0)
csv = os.path.join(tempfile.mkdtemp(), "B.csv")
ipa.convert(data, csv)
d = M.read(csv)
Q, P = d["joints"], d["measured_mm"]       # P in the tracker frame
ur10 = elmcal.load_robot("ur10")
train = np.arange(len(Q)) % 4 != 3
cal, report = C.calibrate_mm(ur10, Q[train], P[train], (0, 0, 109), k=3)
err = np.linalg.norm(P[~train] - C.predict_mm(cal, Q[~train]), axis=1)
print(f"chosen '{report['chosen']}', held-out mean {err.mean():.3f} mm")
assert err.mean() < 0.5
moved = C.reregistered(cal, Q[:31], P[:31])                      # a new tracker set-up from 31 poses
print("re-registered on 31 poses:", np.linalg.norm(P[31:] - C.predict_mm(moved, Q[31:]), axis=1).mean().round(3), "mm")
