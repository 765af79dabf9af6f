import json
import subprocess
import sys

import numpy as np
import pytest

import elmcal
from elmcal.data import measurements as M
from elmcal.control import cell as cells
from elmcal.control import compensation
from elmcal.calibration import error_models
from elmcal.twin import simulation
from elmcal.twin import validation
from elmcal.twin import Twin


@pytest.fixture(scope="module")
def cell():
    return cells.Cell(elmcal.load_robot("ns12-185"))


def run(*a):
    return subprocess.run([sys.executable, "-m", "elmcal", *a], capture_output=True, text=True)


def test_thesis_twin_closed_loop_cuts_mean_error_20x(cell, tmp_path):
    twin = Twin.from_preset("thesis", cell.robot)
    r = validation.krypton_validate(cell, twin, tmp_path / "m.json", seed=3)
    assert r["n_validation"] == 50 and 90 <= r["n_identification"] <= 130
    assert r["n_dropped"] > 0
    assert r["pre"]["mean_mm"] > 1.0
    assert r["pre"]["mean_mm"] >= 20 * r["post"]["mean_mm"]


def test_realistic_twin_lands_near_repeatability(cell, tmp_path):
    twin = Twin.from_preset("realistic", cell.robot, seed=2)
    runs = [validation.krypton_validate(cell, twin, tmp_path / "m.json", seed=s) for s in (1, 2, 3)]
    assert min(r["pre"]["mean_mm"] for r in runs) > 2.0
    # the NS 12-1.85's repeatability is 0.05 mm; compliance, backlash, heat and tracker
    # noise are in the twin: the closed-loop mean error lands within 2x of it
    assert np.mean([r["post"]["mean_mm"] for r in runs]) <= 2 * 0.05


def test_fixed_point_beats_one_shot_closed_loop(cell, tmp_path):
    twin = Twin.from_preset("thesis", cell.robot)
    ident = simulation.simulate(cell, twin, 400, seed=1)
    est, X, names = error_models.fit(ident)
    error_models.save_fit(tmp_path / "m.json", est, X, names, cell)
    targets = cells.sample_targets(60, rng=np.random.default_rng(9))
    Q0, ok = cell.joints_for(targets)
    targets = targets[ok]
    fixed = compensation.compensate(compensation.compensator(tmp_path / "m.json", cell), targets)
    assert (fixed["iterations"] > 1).all()
    one_shot = targets - est.predict(targets)
    Q1, ok1 = cell.joints_for(one_shot)
    err_fixed = np.linalg.norm(cell.to_uframe_mm(twin.measure(fixed["joints"])) - targets, axis=1)
    err_one = np.linalg.norm(cell.to_uframe_mm(twin.measure(Q1)) - targets, axis=1)
    assert err_fixed.mean() < 0.5 * err_one.mean()


def test_guard_stops_wild_corrections_outside_the_training_box(cell, tmp_path):
    twin = Twin.from_preset("thesis", cell.robot)
    small = (1000, 1200, -200, 0, 700, 900)
    ident = simulation.simulate(cell, twin, 150, small, seed=2)
    est, X, names = error_models.fit(ident)
    error_models.save_fit(tmp_path / "m.json", est, X, names, cell)
    far = cells.sample_targets(40, (800, 1400, 100, 399, 312, 600), np.random.default_rng(1))
    # without the guard the model extrapolates: its raw predictions there are off
    raw = est.predict(far)
    true = cell.to_uframe_mm(twin.measure(cell.joints_for(far)[0], noise=False)) - far
    assert np.linalg.norm(raw - true, axis=1).max() > 1.0
    out = compensation.compensate(compensation.compensator(tmp_path / "m.json", cell), far)
    assert set(out["status"]) == {"outside_domain"}
    np.testing.assert_allclose(out["xyz_mm"], far, atol=1e-9)  # skip: sent uncorrected
    clamp = compensation.compensate(compensation.compensator(tmp_path / "m.json", cell, max_correction_mm=4.0, policy="clamp"), far)
    assert np.linalg.norm(clamp["xyz_mm"] - far, axis=1).max() <= 4.0 + 1e-9


def test_unreachable_target_and_other_robot(cell, tmp_path):
    twin = Twin.from_preset("thesis", cell.robot)
    ident = simulation.simulate(cell, twin, 100, seed=2)
    est, X, names = error_models.fit(ident)
    error_models.save_fit(tmp_path / "m.json", est, X, names, cell)
    comp = compensation.compensator(tmp_path / "m.json", cell, policy="clamp")
    out = compensation.compensate(comp, np.array([[5000.0, 0, 500]]))
    assert out["status"][0] == "unreachable" and np.isnan(np.degrees(out["joints"])[0]).all()
    other = cell.robot.perturbed(elmcal.GeometricPerturbation.thesis())  # same URDF text -> same digest
    assert other.urdf_digest() == cell.robot.urdf_digest()
    ur10 = cells.Cell(elmcal.load_robot("ur10"), (0, 0, 0, 0, 0, 0), "", (0, 180, 0))
    with pytest.raises(elmcal.InputError, match="belongs to robot"):
        compensation.compensator(tmp_path / "m.json", ur10)
    m = json.loads((tmp_path / "m.json").read_text())
    assert m["format"] == "elmcal-calibration" and m["version"] == 2 and m["kind"] == "learned"
    m["robot"]["nominal_urdf_digest"] = "ffffffffffffffff"  # edited by hand
    (tmp_path / "x.json").write_text(json.dumps(m))
    with pytest.raises(elmcal.InputError, match="does not match the embedded URDF"):
        compensation.compensator(tmp_path / "x.json", cell)


def test_measurement_csv_errors_name_the_problem(tmp_path):
    f = tmp_path / "d.csv"

    def expect(text, needle):
        f.write_text(text)
        with pytest.raises(elmcal.InputError) as e:
            M.read(f)
        assert needle in str(e.value), str(e.value)

    head = "pose,x_mm,y_mm,z_mm,mx_mm,my_mm,mz_mm\n"
    expect(head + "1,1000,0,800,1001,0,801\n2,1000,0\n", "line 3: 3 fields, the header has 7")
    expect(head + "1,1000,0,800,1001,nan,801\n", "line 2, column my_mm: 'nan' is not finite")
    expect(head + "1,1000,0,800,1001,abc,801\n", "'abc' is not a number")
    expect(head + "1,1.0,0,0.8,1.001,0.0,0.801\n2,1.1,0.1,0.9,1.1,0.1,0.9\n", "look like metres")
    expect("pose,x_mm,y_mm,foo\n1,2,3,4\n", "unknown column(s) ['foo']")
    expect("pose,x_mm,y_mm,mx_mm,my_mm,mz_mm\n1,1000,0,1000,0,800\n", "must come together")
    expect("# only comments\n", "no header line")
    f.write_text("# c\n" + head + "# mid comment\n1,1000,0,800,1001,0,801\n")
    d = M.read(f)
    np.testing.assert_allclose(d["measured_mm"] - d["xyz_mm"], [[1, 0, 1]])


def test_cli_round_trip_json(tmp_path):
    ident, val, model = tmp_path / "id.csv", tmp_path / "val.csv", tmp_path / "m.json"
    assert run("simulate", "--twin", "thesis", "--poses", "150", "--dropout", "0.25", "-o", str(ident)).returncode == 0
    assert run("simulate", "--twin", "thesis", "--poses", "50", "--seed", "7", "-o", str(val)).returncode == 0
    p = run("fit", str(ident), "-o", str(model), "--robot", "ns12-185", "--json")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["robot_fk_vs_nominal_mm"] < 1e-3  # the simulated cell: FK = commanded points
    p = run("evaluate", str(model), str(val), "--json")
    out = json.loads(p.stdout)
    assert {"n", "before", "after", "before_is"} <= set(out) and out["n"] == 50
    assert out["before_is"].startswith("as measured")
    for k in ("before", "after"):
        assert set(out[k]) == {"mean_mm", "rms_mm", "p95_mm", "max_mm"}
    assert out["after"]["mean_mm"] * 20 < out["before"]["mean_mm"]
    p = run("validate", "--twin", "thesis", "--json")
    v = json.loads(p.stdout)
    assert {"pre", "post", "n_identification", "n_validation"} <= set(v)
    cmds = tmp_path / "cmd.csv"
    p = run("compensate", str(model), str(val), "-o", str(cmds), "--robot", "ns12-185")
    assert p.returncode == 0, p.stderr
    c = M.read_commands(cmds)
    assert c["joints"].shape == (50, 6) and set(c["status"]) <= {"ok", "clamped", "outside_domain"}
    pdl = tmp_path / "p.pdl"
    p = run("export-pdl", str(model), str(val), "-o", str(pdl))
    assert p.returncode == 0, p.stderr
    text = pdl.read_text()
    assert "$UFRAME := POS(0, 0, 0, 0, 0, 30, '')" in text and text.count("JNT(wr_JointPos[") == 50
    p = run("iso9283", "--twin", "realistic", "--model", str(model), "--json")
    iso = json.loads(p.stdout)
    assert iso["after"]["AP_max_mm"] < 0.5 * iso["before"]["AP_max_mm"]
    assert 0.02 < iso["before"]["RP_max_mm"] < 0.2
    # bad input: fit on a file without measured columns, nothing written
    bad = tmp_path / "targets.csv"
    bad.write_text("pose,x_mm,y_mm,z_mm\n1,1000,0,800\n")
    p = run("fit", str(bad), "-o", str(tmp_path / "never.json"))
    assert p.returncode == 2 and "no mx_mm,my_mm,mz_mm columns" in p.stderr
    assert not (tmp_path / "never.json").exists()
