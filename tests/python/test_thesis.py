import json
import subprocess
import sys

import numpy as np
import pytest

from elmcal.twin import thesis


@pytest.fixture(scope="module")
def study():
    return thesis.study(n_seeds=4)


def test_sampling_box_is_the_randperm_one():
    P = thesis.thesis_positions(7)
    assert P.shape == (1000, 3)
    assert (P[:, 0].min(), P[:, 0].max()) == (800, 1400)
    assert (P[:, 1].min(), P[:, 1].max()) == (-600, 399)
    assert (P[:, 2].min(), P[:, 2].max()) == (312, 1311)
    assert len(np.unique(P[:, 1])) == 1000  # Y and Z: permutations of 1000 distinct values
    assert not np.array_equal(P, thesis.thesis_positions(8))
    np.testing.assert_array_equal(P, thesis.thesis_positions(7))


def test_dataset_errors_are_measured_minus_commanded():
    ds = thesis.make_dataset(1)
    assert ds["n_unreachable"] == 0 and len(ds["xyz_mm"]) == 1000
    np.testing.assert_allclose(ds["error_mm"], ds["measured_mm"] - ds["xyz_mm"])
    e = np.linalg.norm(ds["error_mm"], axis=1)
    # two links 2 + 3 mm longer: errors of a few mm, never more than 5 mm
    assert 0.5 < e.mean() < 5 and e.max() <= 5.0 + 1e-9


def test_huang_cod_rmse_near_the_thesis_table(study):
    s = study["simulations"]
    assert s["dx"]["test_rmse_mm"] == pytest.approx(0.3095, rel=0.15)
    assert s["dx"]["train_rmse_mm"] == pytest.approx(0.3060, rel=0.15)
    assert s["dy"]["test_rmse_mm"] == pytest.approx(0.1138, rel=0.2)
    assert s["dz"]["train_rmse_mm"] == pytest.approx(0.0296, rel=0.2)
    # |e| from XYZ varies strongly with the weight draw (std ~0.004 mm over seeds)
    assert s["abs"]["test_rmse_mm"] == pytest.approx(0.0118, abs=0.008)


def test_xyz_model_is_ten_times_better_than_dx_from_x(study):
    s = study["simulations"]
    assert s["xyz"]["test_rmse_mm"] * 10 <= s["dx"]["test_rmse_mm"]
    assert s["joints"]["test_rmse_mm"] * 10 <= s["dx"]["test_rmse_mm"]
    # and it is a real model of the error: residual far below the error itself
    assert s["xyz"]["test_rmse_mm"] < 0.01 * s["xyz"]["target_rms_mm"]


def test_thesis_cli_json_and_plots(tmp_path):
    p = subprocess.run([sys.executable, "-m", "elmcal", "thesis", "--seeds", "2", "--json", "--plots",
                        str(tmp_path)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert set(out["simulations"]) == {"dx", "dy", "dz", "abs", "xyz", "joints"}
    for v in out["simulations"].values():
        for k in ("train_rmse_mm", "test_rmse_mm", "test_rmse_mm_std", "train_time_s"):
            assert isinstance(v[k], float)
    pngs = sorted(f.name for f in tmp_path.glob("*.png"))
    assert pngs == ["before_after.png", "fig20_dx.png", "fig21_dy.png", "fig22_dz.png", "fig23_abs.png"]
    assert all((tmp_path / n).read_bytes()[:4] == b"\x89PNG" for n in pngs)


def test_elm_train_predict_cli(tmp_path):
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (300, 2))
    t = np.sin(3 * x[:, 0]) * x[:, 1]
    f = tmp_path / "train.txt"
    np.savetxt(f, np.column_stack([t, x]))
    m = tmp_path / "model.json"
    run = lambda *a: subprocess.run([sys.executable, "-m", "elmcal", "elm", *a], capture_output=True, text=True)
    p = run("train", str(f), "--type", "regression", "--hidden", "40", "--activation", "sig", "-o", str(m))
    assert p.returncode == 0, p.stderr
    assert "TrainingTime =" in p.stdout and "TrainingAccuracy =" in p.stdout
    o = tmp_path / "pred.txt"
    p = run("predict", str(m), str(f), "-o", str(o))
    assert p.returncode == 0, p.stderr
    rmse = float(p.stdout.split("TestingAccuracy = ")[1].split()[0])
    assert rmse < 0.05
    assert len(o.read_text().split()) == 300
    # classification, labels as the first column
    lab = (x[:, 0] > 0).astype(int) + 2 * (x[:, 1] > 0)
    fc = tmp_path / "cls.txt"
    np.savetxt(fc, np.column_stack([lab, x]))
    p = run("train", str(fc), "--type", "classification", "--hidden", "40", "-o", str(tmp_path / "c.json"))
    assert p.returncode == 0, p.stderr
    p = run("predict", str(tmp_path / "c.json"), str(fc))
    assert float(p.stdout.split("TestingAccuracy = ")[1].split()[0]) > 0.9
    # bad lines are named
    bad = tmp_path / "bad.txt"
    bad.write_text("1 2 3\n4 five 6\n")
    p = run("train", str(bad), "-o", str(tmp_path / "x.json"))
    assert p.returncode == 2 and "line 2: 'five' is not a number" in p.stderr
    assert not (tmp_path / "x.json").exists()
