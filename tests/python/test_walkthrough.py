"""The README's "Calibrate your own robot" walkthrough, command for command, on a UR10 twin given
as a user's own URDF: the commands are read from the README itself (so the README cannot drift
from what runs), the files they name are made here, and each step's result is checked."""
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import elmcal
from elmcal.data import measurements as M
from elmcal.twin import Twin

ROOT = Path(__file__).resolve().parents[2]
CONTROLLER = Path(os.environ.get("ELMCAL_CONTROLLER", ROOT / "build/cpp/cpp/tools/elmcal-controller"))


def walkthrough_commands() -> list[str]:
    """The shell commands of the README section, continuation lines joined, in order."""
    text = (ROOT / "README.md").read_text()
    section = text.split("## Calibrate your own robot", 1)[1].split("\n## ", 1)[0]
    cmds = []
    for block in re.findall(r"```sh\n(.*?)```", section, re.S):
        for cmd in re.sub(r"\\\n\s*", " ", block).splitlines():
            cmd = cmd.split("#", 1)[0].strip()
            if cmd:
                cmds.append(cmd)
    return cmds


def write_ipa_layout(sim: dict, path: Path):
    """A simulated measurement as the IPA data set writes it: ';', decimal commas, joints [rad],
    the commanded pose in metres and roll-pitch-yaw."""
    head = ["Timestamp", "Goal x", "Goal y", "Goal z", "Goal roll", "Goal pitch", "Goal yaw",
            "shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
            "wrist_3_joint", "measurement_temperature", "measurement_x", "measurement_y", "measurement_z"]
    robot = elmcal.load_robot("ur10")
    Q = sim["joints"]
    lines = [";".join(head)]
    for i, q in enumerate(Q):
        T = robot.fk(q)
        R = T[:3, :3]
        rpy = (np.arctan2(R[2, 1], R[2, 2]), -np.arcsin(np.clip(R[2, 0], -1, 1)), np.arctan2(R[1, 0], R[0, 0]))
        row = [20201100000000 + i, *(T[:3, 3]), *rpy, *q, 22.0, *sim["measured_mm"][i]]
        lines.append(";".join(f"{v:.9g}".replace(".", ",") for v in row))
    path.write_text("\r\n".join(lines) + "\r\n")


def run(cmd: str, cwd: Path) -> subprocess.CompletedProcess:
    argv = shlex.split(cmd)
    if argv[0] == "elmcal":
        argv = [sys.executable, "-m", "elmcal", *argv[1:]]
    elif argv[0] == "elmcal-controller":
        argv = [str(CONTROLLER), *argv[1:]]
    r = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"{cmd}\n{r.stdout}\n{r.stderr}"
    return r


@pytest.mark.skipif(not CONTROLLER.exists(), reason=f"controller not built at {CONTROLLER}")
def test_the_readme_walkthrough_runs_on_a_twin(tmp_path):
    cmds = walkthrough_commands()
    names = [shlex.split(c)[:2] for c in cmds]
    # The README's steps, in its order: plan, convert (a tracker's CSV, the IPA layout), calibrate, evaluate, report, compensate, program, controller.
    assert [n[1] if n[0] == "elmcal" else n[0] for n in names] == \
        ["plan", "convert", "convert", "calibrate", "evaluate", "report", "compensate", "export", "elmcal-controller"], cmds

    # The user's robot: a URDF file of their own (here the UR10's, copied under another name). Its
    # planned poses are measured on a twin as a tracker would, in the IPA layout; poses measured later too.
    shutil.copy(elmcal.preset_path("ur10"), tmp_path / "my_arm.urdf")
    out = {"plan": run(cmds[0], tmp_path)}
    plan = M.read(tmp_path / "plan.csv")
    assert "measured_mm" not in plan and len(plan["joints"]) >= 60
    robot = elmcal.load_robot(str(tmp_path / "my_arm.urdf"))
    twin = Twin.from_preset("ur10", robot, seed=1)  # measured at the flange, as `simulate` measures later.csv
    measured = twin.measure(plan["joints"]) * 1000.0
    write_ipa_layout({"joints": plan["joints"], "measured_mm": measured}, tmp_path / "measurements.csv")
    # the same measurements as a tracker's export in a layout of its own (radians, its own names)
    rows = ["Point,q1,q2,q3,q4,q5,q6,X,Y,Z"] + [",".join([f"P{i + 1}", *(f"{v:.12g}" for v in np.radians(q)),
                                                         *(f"{v:.9f}" for v in m)])
                                                for i, (q, m) in enumerate(zip(np.degrees(plan["joints"]), measured))]
    (tmp_path / "tracker_export.csv").write_text("\n".join(rows) + "\n")
    subprocess.run([sys.executable, "-m", "elmcal", "simulate", "--robot", "my_arm.urdf", "--twin", "ur10",
                    "--poses", "120", "--seed", "2", "--box=-500,500,400,900,100,700", "-o", "later.csv", "--quiet"],
                   cwd=tmp_path, check=True, capture_output=True)
    later = M.read(tmp_path / "later.csv")
    # a robot program holds its joints: the seeds (without them, a target in another branch than the
    # plan's poses may find no seed that reaches it)
    M.write(tmp_path / "program.csv", xyz_mm=later["xyz_mm"], orientation_deg=later["orientation_deg"],
            joints=later["joints"])

    for cmd in cmds[1:]:
        out[shlex.split(cmd)[1] if cmd.startswith("elmcal ") else "controller"] = run(cmd, tmp_path)

    # convert: the IPA layout read back as the joints and points it holds, and the tracker's own
    # layout (the README's first convert, again to another file) as the same
    meas = M.read(tmp_path / "meas.csv")
    assert np.allclose(np.degrees(meas["joints"]), np.degrees(plan["joints"]), atol=1e-6)
    run(cmds[1].replace("-o meas.csv", "-o meas_csv.csv"), tmp_path)
    mc = M.read(tmp_path / "meas_csv.csv")
    assert np.allclose(np.degrees(mc["joints"]), np.degrees(meas["joints"]), atol=1e-6)
    assert np.allclose(mc["measured_mm"], meas["measured_mm"], atol=1e-5) and mc["measured_frame"] == "tracker"
    # calibrate: a calibration, a calibrated URDF the core reads, a report folder; the held-out
    # error of the chosen model below the nominal's
    cal = elmcal.core.Calibration.load(str(tmp_path / "cal.json"))
    rep = json.loads(cal.report_json)
    assert rep["holdout"][rep["chosen"]]["rms_mm"] < rep["holdout"]["nominal"]["rms_mm"]
    assert elmcal.RobotModel.from_urdf_file(str(tmp_path / "my_arm_calibrated.urdf")).dof == 6
    assert (tmp_path / "report" / "report.html").is_file()
    # it says which joint ranges were measured, each as a share of what the joint can do
    ranges = out["calibrate"].stdout.split("measured joint ranges [deg]")[1].split("\n", 1)[1].strip()
    calq = np.degrees(meas["joints"])
    first = re.match(r"(\S+) (-?\d+)\.\.(-?\d+) \((\d+) %\)", ranges)
    assert first.group(1) == robot.joint_names[0]
    assert (int(first.group(2)), int(first.group(3))) == (round(calq[:, 0].min()), round(calq[:, 0].max()))
    assert int(first.group(4)) == round(100 * min(np.ptp(calq[:, 0]) / 360.0, 1.0))
    # evaluate on the later poses, re-registered: after below before
    # one meaning per word: "as measured" (measured - commanded), "nominal (registered)" (kinematics
    # alone, registered on the data), "calibrated", in evaluate, report and calibrate alike
    text = out["evaluate"].stdout
    before = float(re.search(r"nominal \(registered\).*?rms ([\d.]+)", text, re.S).group(1))
    after = float(re.search(r"calibrated.*?rms ([\d.]+)", text, re.S).group(1))
    assert after < 0.5 * before, text
    assert "before" not in text and "after" not in text and "raw" not in text, text
    page = (tmp_path / "report-later" / "report.html").read_text()
    assert "nominal (registered)" in page and "mean error calibrated" in page and "error before" not in page
    assert "nominal (registered)" in out["calibrate"].stdout and "calibrated" in out["calibrate"].stdout
    assert (tmp_path / "report-later" / "report.html").is_file()
    # compensate, the program, controller: every target has its row and joints, and the controller's
    # commands are compensate's (one engine)
    py, cpp = M.read_commands(tmp_path / "commands.csv"), M.read_commands(tmp_path / "controller.csv")
    assert len(py["status"]) == len(later["xyz_mm"]) == len(cpp["status"])
    assert all(s in ("ok", "outside_domain") for s in py["status"]), py["status"]
    # the plan keeps every link above the floor; `simulate`'s later poses need not, and some lie in
    # configurations the plan did not cover: compensated there without the joint-error term, and named
    assert np.mean([s == "ok" for s in py["status"]]) > 0.8
    assert list(py["status"]) == list(cpp["status"])
    # per target, the parts that fell back to their parent stage: named where the status says so, the
    # same in both (one engine, one word)
    assert py["outside"] == cpp["outside"]
    assert all((o != "") == (s == "outside_domain") for s, o in zip(py["status"], py["outside"])), py["outside"]
    assert all(set(o.split("+")) <= {f"series_j{j}" for j in range(1, 7)} | {"compliance", "residual"}
               for o in py["outside"] if o)
    assert np.nanmax(np.abs(np.degrees(py["joints"]) - np.degrees(cpp["joints"]))) < 1e-6
    # the robot's program (a UR: URScript) visits compensate's joints
    from elmcal.control import programs

    script = programs.read_urscript_joints((tmp_path / "program.script").read_text())
    np.testing.assert_allclose(script, np.degrees(py["joints"])[~np.isnan(np.degrees(py["joints"])).any(axis=1)], atol=1e-6)
