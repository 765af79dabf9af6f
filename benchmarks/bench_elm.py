"""ELM fit/predict through Python, side by side on the same data in one run:
elmcal (C++ core) vs a NumPy pinv ELM (the thesis's MATLAB in NumPy) vs hpelm.
Fit 800 x 20 sigmoid neurons (the thesis's size), predict one sample.

    .venv/bin/pip install hpelm        # optional: `pip install .[bench]`
    .venv/bin/python benchmarks/bench_elm.py [--json]
"""
import argparse
import json
import os
import subprocess
import sys
import warnings

import numpy as np

from elmcal import _core
from elmcal.twin import bench, thesis


def numpy_elm_fit(X, T, L=20, seed=0):
    rng = np.random.default_rng(seed)
    W = rng.uniform(-1, 1, (L, X.shape[1]))
    b = rng.uniform(0, 1, L)
    H = 1 / (1 + np.exp(-(X @ W.T + b)))
    return W, b, np.linalg.pinv(H) @ T


def numpy_elm_predict(model, x):
    W, b, beta = model
    return (1 / (1 + np.exp(-(x @ W.T + b)))) @ beta


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--no-baseline", action="store_true", help=argparse.SUPPRESS)  # set in the child run
    a = ap.parse_args()
    ds = thesis.make_dataset(1)
    X = ds["xyz_mm"][:800] / 1000
    T = ds["error_mm"][:800]
    rows = {}
    opts = [_core.ElmOptions(hidden=20, seed=s + 1) for s in range(a.repeats)]
    rows["elmcal fit 800x20"] = bench.time_calls(lambda o: _core.Elm(o).fit(X, T), [(o,) for o in opts], warmup=10)
    ropts = [_core.ElmOptions(hidden=20, seed=s + 1, solver="ridge", alpha=1e-8) for s in range(a.repeats)]
    rows["elmcal ridge fit 800x20"] = bench.time_calls(lambda o: _core.Elm(o).fit(X, T), [(o,) for o in ropts],
                                                       warmup=10)
    rows["numpy pinv fit 800x20"] = bench.time_calls(lambda s: numpy_elm_fit(X, T, seed=s),
                                                     [(s,) for s in range(a.repeats)], warmup=10)
    e = _core.Elm(opts[0])
    e.fit(X, T)
    m = numpy_elm_fit(X, T)
    xs = [(X[i % 800].copy(),) for i in range(20000)]
    rows["elmcal predict_one"] = bench.time_calls(e.predict_one, xs)
    rows["numpy predict one"] = bench.time_calls(lambda x: numpy_elm_predict(m, x), xs)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import hpelm

        def hp_fit(_):
            h = hpelm.ELM(3, 3, precision="double")
            h.add_neurons(20, "sigm")
            h.train(X, T, "r")
            return h

        rows["hpelm fit 800x20"] = bench.time_calls(hp_fit, [(s,) for s in range(a.repeats)], warmup=10)
        h = hp_fit(0)
        rows["hpelm predict one"] = bench.time_calls(lambda x: h.predict(x[None]), xs[:5000])
    except ImportError:
        pass
    level = _core.simd_level()
    if not a.no_baseline and level != "baseline":
        # The same elmcal calls with the portable kernels (what a CPU without AVX2 gets), in a child
        # process because the level is fixed at the first use.
        child = subprocess.run([sys.executable, __file__, "--json", "--no-baseline", "--repeats", str(a.repeats)],
                               env=dict(os.environ, ELMCAL_SIMD="baseline"), capture_output=True, text=True,
                               check=True)
        for k, v in json.loads(child.stdout)["rows"].items():
            if k.startswith("elmcal"):
                rows[k + " [baseline]"] = v
    if a.json:
        print(json.dumps({"simd_level": level, "rows": rows}))
        return
    print("elmcal Python ELM benchmark: thesis dataset (seed 1), 800 x 3 -> 3, 20 sigmoid neurons; "
          f"elmcal kernels: {level}")
    print(bench.format_table(rows, "  per call"))
    if "hpelm fit 800x20" in rows:
        hp = rows["hpelm fit 800x20"]["median_us"]
        print(f"  median fit time relative to hpelm (>1: elmcal faster): cod {hp / rows['elmcal fit 800x20']['median_us']:.2f}x, "
              f"ridge {hp / rows['elmcal ridge fit 800x20']['median_us']:.2f}x; vs NumPy pinv: cod "
              f"{rows['numpy pinv fit 800x20']['median_us'] / rows['elmcal fit 800x20']['median_us']:.2f}x")


if __name__ == "__main__":
    main()
