"""The robots a user brings, as twins made to break the tool (figures, not a test): an 8-joint arm
(a lifting torso and a 7-joint WAM, 40 planned poses, the marker body's point 94 mm off the flange
unknown, a motion-capture layout) at two noise levels, through plan -> convert -> calibrate ->
evaluate on a later session -> compensate -> elmcal-controller, and a UR10 on a 2 m track.
The chains are the tests' (tests/python/test_eight_joints.py, test_prismatic.py), run here to print.

    .venv/bin/python benchmarks/bench_other_robots.py
"""
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "python"))
import test_eight_joints as eight  # noqa: E402


def main():
    print("8 joints (lift + WAM), 40 planned poses (30 calibrated, every 4th held out), later session 40 poses:")
    print(f"  {'noise_um':>8} {'tool point found [mm]':>24} {'held out: nominal':>18} {'kinematic':>10} {'chosen':>22}"
          f" {'later: nominal reg.':>20} {'calibrated':>11} {'landed: nominal IK':>19} {'compensated':>12}")
    for noise in (1000.0, 100.0):
        with tempfile.TemporaryDirectory() as d:
            r = eight.chain(Path(d), noise)
        rep, ev, h = r["rep"], r["evaluate"], r["rep"]["holdout"]
        tool = ",".join(f"{v:.1f}" for v in rep["tool_point_mm"])
        print(f"  {noise:8.0f} {tool:>24} {h['nominal']['mean_mm']:18.3f} {h['kinematic']['mean_mm']:10.3f} "
              f"{rep['chosen'] + ' ' + format(h[rep['chosen']]['mean_mm'], '.3f'):>22} "
              f"{ev['nominal_registered']['mean_mm']:20.3f} {ev['after']['mean_mm']:11.3f} {r['plain_mm']:19.3f} "
              f"{r['landed_mm']:12.3f}")
    print(f"  (true tool point {','.join(f'{v:.1f}' for v in eight.TOOL_MM)} mm; the twin's noise_um is the "
          "tracker term: 0.5 * noise per axis)")


if __name__ == "__main__":
    main()
