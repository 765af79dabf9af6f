import json

import numpy as np
import pytest

import elmcal
from elmcal import _core
from elmcal.calibration.elm import ELMClassifier, ELMRegressor, load, save


def opts(**kw):
    return _core.ElmOptions(**kw)


def toy(n=300, d=3, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (n, d))
    Y = np.column_stack([np.sin(2 * X[:, 0]) + X[:, 1] ** 2, np.cos(X @ np.arange(1, d + 1))])
    return X, Y


@pytest.mark.parametrize("n, L", [(200, 20), (30, 20), (10, 40)])
def test_cod_equals_numpy_pinv_including_rank_deficient(n, L):
    X, Y = toy(n)
    e = _core.Elm(opts(hidden=L, solver="cod", init="huang", seed=3))
    if n < L:
        r = e.fit(X, Y)
        assert r.underdetermined and "fewer samples" in r.warning
    else:
        r = e.fit(X, Y)
    H = e.hidden_output(X)
    beta = np.linalg.pinv(H) @ Y
    # same Moore-Penrose solution: equal predictions and equal (minimum) norm
    np.testing.assert_allclose(H @ e.output_weights, H @ beta, atol=1e-8)
    np.testing.assert_allclose(np.linalg.norm(e.output_weights), np.linalg.norm(beta), rtol=1e-6)
    assert r.rank == np.linalg.matrix_rank(H)


def test_ridge_tiny_lambda_agrees_with_cod_on_well_conditioned_H():
    X, Y = toy(2000)
    kw = dict(hidden=15, init="standardized", seed=2)
    a = _core.Elm(opts(solver="cod", **kw))
    a.fit(X, Y)
    b = _core.Elm(opts(solver="ridge", alpha=1e-12, chunk_rows=97, **kw))
    b.fit(X, Y)
    assert np.linalg.cond(a.hidden_output(X)) < 1e4
    np.testing.assert_allclose(a.predict(X), b.predict(X), atol=1e-7)


def test_press_equals_brute_force_loo():
    X, Y = toy(60)
    o = opts(hidden=12, solver="ridge", alpha=1e-3, init="huang", seed=4)
    press = _core.loo_residuals(X, Y, o)
    e = _core.Elm(o)
    e.initialize(X)
    H = e.hidden_output(X)
    brute = np.empty_like(Y)
    for i in range(len(X)):
        m = np.arange(len(X)) != i
        beta = np.linalg.solve(H[m].T @ H[m] + 1e-3 * np.eye(12), H[m].T @ Y[m])
        brute[i] = Y[i] - H[i] @ beta
    np.testing.assert_allclose(press, brute, rtol=1e-7, atol=1e-10)
    # select_by_loo reports the same RMSE for that (hidden, alpha)
    sel = _core.select_by_loo(X, Y, [12], [1e-3], o)
    assert sel.loo_rmse == pytest.approx(np.sqrt(np.mean(brute ** 2)), rel=1e-7)


def test_select_by_loo_picks_the_minimum_of_its_table():
    X, Y = toy(400)
    sel = _core.select_by_loo(X, Y, [5, 20, 80], [1e-8, 1e-4, 1.0], opts(solver="ridge", init="standardized"))
    best = min(sel.table, key=lambda r: r.loo_rmse)
    assert (sel.hidden, sel.alpha) == (best.hidden, best.alpha)
    assert len(sel.table) == 9


def test_kfold_agrees_with_loo_and_ranks_models():
    X, Y = toy(300)
    good = opts(hidden=30, solver="ridge", alpha=1e-6, init="huang")
    poor = opts(hidden=3, solver="ridge", alpha=1e-6, init="huang")
    k_good, k_poor = _core.kfold_rmse(X, Y, 10, good), _core.kfold_rmse(X, Y, 10, poor)
    loo_good = np.sqrt(np.mean(_core.loo_residuals(X, Y, good) ** 2))
    assert 0.7 < k_good / loo_good < 1.4
    assert k_good < k_poor
    with pytest.raises(elmcal.InputError, match="k must be in"):
        _core.kfold_rmse(X, Y, 1, good)


def test_save_load_predict_bit_identical(tmp_path, ns12):
    X, Y = toy(200)
    est = ELMRegressor(n_hidden=25, init="standardized", solver="ridge", alpha=1e-6).fit(X, Y)
    p = tmp_path / "m.json"
    save(p, est, inputs=["a_m", "b_m", "c_m"], outputs=["u_mm", "v_mm"], robot=ns12, extra={"note": "t"})
    elm, meta = load(p)
    np.testing.assert_array_equal(elm.predict(X), est.predict(X))
    np.testing.assert_array_equal(elm.predict_one(X[3]), est.elm_.predict_one(X[3]))
    assert meta.inputs == ["a_m", "b_m", "c_m"] and meta.robot_urdf_digest == ns12.urdf_digest()
    assert json.loads(meta.extra_json) == {"note": "t"} and meta.n_train == 200
    assert not list(tmp_path.glob("*.tmp*"))


def test_corrupt_truncated_and_unknown_version_files(tmp_path):
    X, Y = toy(50)
    est = ELMRegressor(n_hidden=5).fit(X, Y)
    p = tmp_path / "m.json"
    save(p, est)
    text = p.read_text()
    (tmp_path / "trunc.json").write_text(text[: len(text) // 2])
    with pytest.raises(elmcal.Error, match="not valid JSON"):
        load(tmp_path / "trunc.json")
    d = json.loads(text)
    d["version"] = 99
    (tmp_path / "v99.json").write_text(json.dumps(d))
    with pytest.raises(elmcal.Error, match="format version 99 is not supported"):
        load(tmp_path / "v99.json")
    d = json.loads(text)
    del d["biases"]
    (tmp_path / "nob.json").write_text(json.dumps(d))
    with pytest.raises(elmcal.Error, match="missing field 'biases'"):
        load(tmp_path / "nob.json")
    d = json.loads(text)
    d["input_weights"] = d["input_weights"][:-1]
    (tmp_path / "rows.json").write_text(json.dumps(d))
    with pytest.raises(elmcal.Error, match="input_weights rows is 4, expected 5"):
        load(tmp_path / "rows.json")
    with pytest.raises(elmcal.Error, match="cannot open model file"):
        load(tmp_path / "none.json")
    # a failed save leaves nothing behind and the old file intact
    with pytest.raises(elmcal.Error, match="cannot write model file"):
        save(tmp_path / "missing_dir" / "m.json", est)
    assert load(p)[0].n_inputs == 3


def test_bad_inputs_raise_clear_errors():
    X, Y = toy(50)
    Xn = X.copy()
    Xn[4, 1] = np.nan
    with pytest.raises(elmcal.InputError, match="non-finite value nan at row 4, column 1"):
        ELMRegressor().fit(Xn, Y)
    Xc = X.copy()
    Xc[:, 2] = 0.5
    with pytest.raises(elmcal.InputError, match="column 2 is constant"):
        ELMRegressor().fit(Xc, Y)
    with pytest.raises(elmcal.InputError, match="X has 50 rows but the targets have 49"):
        ELMRegressor().fit(X, Y[:49])
    with pytest.raises(elmcal.InputError, match="predict before fit"):
        ELMRegressor().predict(X)
    with pytest.raises(elmcal.InputError, match="at least 1, got 0"):
        ELMRegressor(n_hidden=0).fit(X, Y)
    with pytest.raises(elmcal.InputError, match="X has 2 features, the model was fitted with 3"):
        ELMRegressor(n_hidden=5).fit(X, Y).predict(X[:, :2])
    with pytest.raises(elmcal.InputError, match="expected a 2-D array"):
        ELMRegressor().fit(X[:, 0], Y)


def test_fewer_samples_than_neurons_warns_and_interpolates():
    X, Y = toy(10)
    with pytest.warns(UserWarning, match="fewer samples"):
        est = ELMRegressor(n_hidden=40, init="huang", solver="cod").fit(X, Y)
    np.testing.assert_allclose(est.predict(X), Y, atol=1e-6)


def test_classification_on_generated_problem():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(600, 2))
    y = np.where(X[:, 0] ** 2 + X[:, 1] ** 2 < 1.0, 7, np.where(X[:, 0] > 0, 3, 5))
    clf = ELMClassifier(n_hidden=60).fit(X[:400], y[:400])
    assert set(clf.classes_) == {3, 5, 7}
    assert clf.fit_report_.train_accuracy > 0.9
    assert clf.score(X[400:], y[400:]) > 0.9


def test_sklearn_cross_val_score_and_grid_search():
    sk = pytest.importorskip("sklearn.model_selection")
    X, Y = toy(300)
    scores = sk.cross_val_score(ELMRegressor(n_hidden=30), X, Y[:, 0], cv=3)
    assert scores.shape == (3,) and scores.min() > 0.9
    gs = sk.GridSearchCV(ELMRegressor(), {"n_hidden": [2, 40], "alpha": [1e-6]}, cv=3).fit(X, Y[:, 0])
    assert gs.best_params_["n_hidden"] == 40
    from sklearn.base import clone

    c = clone(ELMRegressor(n_hidden=7, activation="tanh"))
    assert c.get_params()["n_hidden"] == 7 and c.set_params(alpha=0.5).alpha == 0.5


def test_same_seed_same_weights():
    X, Y = toy(80)
    a = _core.Elm(opts(hidden=10, seed=42))
    b = _core.Elm(opts(hidden=10, seed=42))
    a.fit(X, Y)
    b.fit(X, Y)
    np.testing.assert_array_equal(a.input_weights, b.input_weights)
    c = _core.Elm(opts(hidden=10, seed=43))
    c.fit(X, Y)
    assert not np.array_equal(a.input_weights, c.input_weights)


@pytest.mark.parametrize("act", ["sig", "sin", "hardlim", "tanh", "rbf"])
def test_activations_fit(act):
    X, Y = toy(400)
    est = ELMRegressor(n_hidden=80, activation=act).fit(X, Y[:, 0])
    assert est.score(X, Y[:, 0]) > (0.5 if act == "hardlim" else 0.95)


_LEVEL_SCRIPT = """
import json, sys, numpy as np
from elmcal import _core
rng = np.random.default_rng(4)
X = rng.uniform(-1, 1, (803, 3)); Y = np.column_stack([np.sin(3 * X[:, 0]), X[:, 1] * X[:, 2]])
out = {"level": _core.simd_level()}
for solver in ("cod", "ridge"):
    e = _core.Elm(_core.ElmOptions(hidden=37, solver=solver, alpha=1e-8, seed=5, init="standardized"))
    e.fit(X, Y)
    out[solver] = e.predict(X[:50]).tolist()
    out[solver + "_one"] = e.predict_one(X[7]).tolist()
print(json.dumps(out))
"""


def _run_level(level):
    import os
    import subprocess
    import sys

    env = dict(os.environ, ELMCAL_SIMD=level)
    return subprocess.run([sys.executable, "-c", _LEVEL_SCRIPT], env=env, capture_output=True, text=True)


def test_simd_levels_agree_to_rounding_and_bad_level_is_named():
    here = json.loads(_run_level(_core.simd_level()).stdout)
    base = _run_level("baseline")
    assert base.returncode == 0, base.stderr
    base = json.loads(base.stdout)
    assert base["level"] == "baseline" and here["level"] == _core.simd_level()
    for key in ("cod", "ridge", "cod_one", "ridge_one"):
        np.testing.assert_allclose(base[key], here[key], rtol=0, atol=1e-9, err_msg=key)
    bad = _run_level("avx9000")
    assert bad.returncode != 0 and "ELMCAL_SIMD='avx9000' names no level" in bad.stderr
    import os
    import subprocess
    import sys

    cli = subprocess.run([sys.executable, "-m", "elmcal", "info", "--robot", "ns12-185"], capture_output=True,
                         text=True, env=dict(os.environ, ELMCAL_SIMD="avx9000"))
    assert cli.returncode == 2 and "names no level" in cli.stderr and "Traceback" not in cli.stderr
