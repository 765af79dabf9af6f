"""Kinematics timings through Python: FK, analytic IK and KDL IK, single calls
and vectorised over N = 10,000 (median, p99 and worst per call).

    .venv/bin/python benchmarks/bench_kinematics.py [--json]
"""
import argparse
import json
import platform

import elmcal
from elmcal.twin import bench


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="ns12-185")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    robot = elmcal.load_robot(a.robot)
    t = bench.kinematics_timings(robot, n_single=20000, n_batch=10000, n_kdl=2000)
    if a.json:
        print(json.dumps(t))
        return
    print(f"elmcal Python kinematics benchmark, robot '{a.robot}', Python {platform.python_version()}")
    print(bench.format_table(t, "  per call; *_batch = one vectorised call over N = 10,000, per item"))
    print(f"  analytic IK is {t['ik_kdl_single']['median_us'] / t['ik_analytic_single']['median_us']:.0f}x "
          "faster than KDL LMA IK through Python (median, single calls)")


if __name__ == "__main__":
    main()
