"""02: the thesis's ELM and the recommended one on the thesis dataset; save and load."""
import os
import tempfile

import numpy as np

from elmcal.twin import thesis
from elmcal.calibration.elm import ELMRegressor, load, save

ds = thesis.make_dataset(seed=1)                 # 1000 poses, e = measured - commanded [mm]
X, E = ds["xyz_mm"] / 1000, ds["error_mm"]
thesis_like = ELMRegressor(n_hidden=20, init="huang", solver="cod").fit(X[:800, :1], E[:800, 0])
rmse = np.sqrt(np.mean((E[800:, 0] - thesis_like.predict(X[800:, :1])) ** 2))
print(f"dX from X (thesis): test RMSE {rmse:.4f} mm")
est = ELMRegressor(n_hidden="auto").fit(X[:800], E[:800])
rmse3 = np.sqrt(np.mean(np.sum((E[800:] - est.predict(X[800:])) ** 2, axis=1)))
print(f"XYZ -> dXYZ: test RMSE {rmse3:.5f} mm with {est.hidden_} neurons")
assert rmse3 * 10 < rmse

path = os.path.join(tempfile.mkdtemp(), "model.json")
save(path, est, inputs=["x_m", "y_m", "z_m"], outputs=["dx_mm", "dy_mm", "dz_mm"])
elm, meta = load(path)
assert np.array_equal(elm.predict(X[800:]), est.predict(X[800:]))
print("saved and reloaded bit-identically:", meta.outputs)
