"""Extreme Learning Machines with a scikit-learn face.

``ELMRegressor`` and ``ELMClassifier`` follow scikit-learn's conventions
(``fit``/``predict``/``score``, ``get_params``/``set_params``) and work in
``cross_val_score`` and ``GridSearchCV``; the arithmetic is the C++ core's
``elmcal.core.Elm``."""
from __future__ import annotations

import json
import warnings

import numpy as np

from elmcal import core
from elmcal.core import InputError

try:  # scikit-learn is optional; with it the estimators are full sklearn citizens
    from sklearn.base import BaseEstimator, ClassifierMixin, RegressorMixin
except ImportError:  # pragma: no cover - exercised only without scikit-learn
    import inspect

    class BaseEstimator:
        def get_params(self, deep=True):
            names = [p for p in inspect.signature(type(self).__init__).parameters if p != "self"]
            return {n: getattr(self, n) for n in names}

        def set_params(self, **params):
            valid = self.get_params()
            for k, v in params.items():
                if k not in valid:
                    raise ValueError(f"invalid parameter '{k}' for {type(self).__name__}")
                setattr(self, k, v)
            return self

        def __repr__(self):
            args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
            return f"{type(self).__name__}({args})"

    class RegressorMixin:
        def score(self, X, y, sample_weight=None):
            y = np.asarray(y, float)
            p = self.predict(X)
            return 1.0 - ((y - p) ** 2).sum() / ((y - y.mean(axis=0)) ** 2).sum()

    class ClassifierMixin:
        def score(self, X, y, sample_weight=None):
            return float(np.mean(self.predict(X) == np.asarray(y)))


def _as_2d(X, what="X"):
    X = np.asarray(X, dtype=float)
    if X.ndim == 1:
        raise InputError(f"{what}: expected a 2-D array (n_samples, n_features), got shape {X.shape}; "
                         "reshape a single feature with X.reshape(-1, 1)")
    if X.ndim != 2:
        raise InputError(f"{what}: expected a 2-D array (n_samples, n_features), got shape {X.shape}")
    return X


def _options(hidden, activation, init, solver, alpha, seed):
    return core.ElmOptions(hidden=int(hidden), activation=activation, init=init, solver=solver,
                            alpha=float(alpha), seed=int(seed))


_DEFAULT = core.ElmOptions()  # the defaults are the C++ option struct's (one set, in C++)


class _ELMBase(BaseEstimator):
    def __init__(self, n_hidden=_DEFAULT.hidden, activation=core.name_of(_DEFAULT.activation),
                 init=core.name_of(_DEFAULT.init), solver=core.name_of(_DEFAULT.solver), alpha=_DEFAULT.alpha,
                 random_state=_DEFAULT.seed):
        self.n_hidden = n_hidden
        self.activation = activation
        self.init = init
        self.solver = solver
        self.alpha = alpha
        self.random_state = random_state

    def _check_fitted(self):
        if not hasattr(self, "elm_"):
            raise InputError(f"{type(self).__name__}: predict before fit (call fit first)")

    def _check_X(self, X):
        X = _as_2d(X)
        if X.shape[1] != self.n_features_in_:
            raise InputError(f"X has {X.shape[1]} features, the model was fitted with {self.n_features_in_}")
        return X

    def _warn(self, report):
        if report.warning:
            warnings.warn(report.warning, UserWarning, stacklevel=3)


class ELMRegressor(RegressorMixin, _ELMBase):
    """ELM regression. ``n_hidden`` may be ``"auto"``: hidden size and ``alpha``
    (the ridge regularisation) chosen by the closed-form leave-one-out error (PRESS).

    Parameters: n_hidden (int or "auto"), activation ("sig", "sin", "hardlim",
    "tanh", "rbf"), init ("huang" as the thesis, or "standardized"), solver
    ("cod" Moore-Penrose, or "ridge"), alpha (ridge regularisation), random_state. With "auto" on
    more than SelectionGrid.max_rows rows (10,000) the choice is made on a seeded subset of them
    and the model then fitted on all (memory per row: the inputs and outputs only)."""

    def fit(self, X, y):
        X = _as_2d(X)
        y = np.asarray(y, dtype=float)
        self._y_1d = y.ndim == 1
        Y = y.reshape(-1, 1) if y.ndim == 1 else y
        if Y.ndim != 2:
            raise InputError(f"y: expected 1-D or 2-D targets, got shape {y.shape}")
        hidden, alpha, solver = self.n_hidden, self.alpha, self.solver
        self.selection_ = None
        if isinstance(hidden, str):
            if hidden != "auto":
                raise InputError(f"n_hidden must be an integer or 'auto', got '{hidden}'")
            defaults = core.SelectionGrid()  # one set of defaults: the C++ struct
            Xs, Ys = X, Y
            if X.shape[0] > defaults.max_rows:  # select on a seeded subset; the final fit takes every row
                rows = np.sort(np.random.default_rng(self.random_state).choice(X.shape[0], defaults.max_rows,
                                                                               replace=False))
                Xs, Ys = X[rows], Y[rows]
            grid = [h for h in defaults.hidden if h <= max(10, Xs.shape[0] // 2)]
            sel = core.select_by_loo(Xs, Ys, grid, list(defaults.alpha),
                                      _options(grid[0], self.activation, self.init, "ridge", 1.0, self.random_state))
            hidden, alpha, solver = sel.hidden, sel.alpha, "ridge"
            self.selection_ = sel
        self.hidden_, self.alpha_ = int(hidden), float(alpha)
        self.elm_ = core.Elm(_options(hidden, self.activation, self.init, solver, alpha, self.random_state))
        self.fit_report_ = self.elm_.fit(X, Y)
        self._warn(self.fit_report_)
        self.n_features_in_ = X.shape[1]
        self.n_outputs_ = Y.shape[1]
        self.n_train_ = X.shape[0]
        return self

    def predict(self, X):
        self._check_fitted()
        Y = self.elm_.predict(self._check_X(X))
        return Y[:, 0] if self._y_1d else Y


class ELMClassifier(ClassifierMixin, _ELMBase):
    """ELM classification as the thesis's elm_train with Elm_Type = 1: one output
    neuron per class, one-hot +-1 targets, label = argmax."""

    def fit(self, X, y):
        X = _as_2d(X)
        y = np.asarray(y)
        if y.ndim != 1:
            raise InputError(f"y: expected 1-D labels, got shape {y.shape}")
        self.classes_, codes = np.unique(y, return_inverse=True)
        if self.classes_.size < 2:
            raise InputError("ELMClassifier needs at least 2 distinct labels")
        self.elm_ = core.Elm(_options(self.n_hidden, self.activation, self.init, self.solver, self.alpha,
                                       self.random_state))
        self.fit_report_ = self.elm_.fit_labels(X, codes.astype(np.int64).tolist())
        self._warn(self.fit_report_)
        self.n_features_in_ = X.shape[1]
        self.n_train_ = X.shape[0]
        return self

    def decision_function(self, X):
        self._check_fitted()
        return self.elm_.predict(self._check_X(X))

    def predict(self, X):
        return self.classes_[np.argmax(self.decision_function(X), axis=1)]


def save(path, estimator, inputs=None, outputs=None, robot=None, extra=None):
    """Write a fitted ELMRegressor/ELMClassifier (or a core Elm) as an elmcal
    model file (atomic). inputs/outputs: names with units; robot: a RobotModel
    the model belongs to; extra: a JSON-serialisable dict stored verbatim."""
    elm = getattr(estimator, "elm_", estimator)
    if not isinstance(elm, core.Elm) or not elm.is_fitted:
        raise InputError("save: expected a fitted ELM estimator")
    meta = core.ModelMeta()
    meta.inputs = list(inputs) if inputs is not None else [f"x{i}" for i in range(elm.n_inputs)]
    meta.outputs = list(outputs) if outputs is not None else [f"y{i}" for i in range(elm.n_outputs)]
    rep = getattr(estimator, "fit_report_", None)
    if rep is not None:
        meta.train_rmse = [float(v) for v in rep.train_rmse_per_output]
        meta.train_time_s = rep.train_time_s
    meta.n_train = int(getattr(estimator, "n_train_", 0))
    if robot is not None:
        meta.robot_name = robot.name
        meta.robot_urdf_digest = robot.urdf_digest()
    meta.extra_json = json.dumps(extra or {})
    core.save_model(str(path), elm, meta)


def load(path) -> "tuple[core.Elm, core.ModelMeta]":
    """(Elm, ModelMeta) from an elmcal model file."""
    return core.load_model(str(path))
