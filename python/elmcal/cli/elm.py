"""`thesis`, `elm train`, `elm predict`: the thesis's ELM commands."""
from __future__ import annotations


import numpy as np

from .. import InputError
from ._args import emit

def cmd_thesis(args) -> int:
    from .. import thesis

    if args.seeds < 1:
        raise InputError(f"--seeds must be at least 1, got {args.seeds}")
    res = thesis.study(args.seeds)
    plots = []
    if args.plots:
        from .. import plots as P

        plots = P.thesis_plots(res, args.plots)
    sims = res["simulations"]
    if args.json:
        out = {k: v for k, v in res.items() if not k.startswith("_")}
        out["plots"] = plots
        emit(out)
        return 0
    print(f"== Thesis study: NS 12-1.85, upper arm +2 mm, forearm +3 mm; {res['n_poses']} poses "
          f"POS(x,y,z,0,90,0,'W') in $UFRAME 30 deg, {res['n_train']} train / rest test; "
          f"{res['seeds']} seeds ==")
    print(f"  unreachable poses per seed (dropped): at most {res['unreachable_per_seed_max']}")
    print(f"  {'simulation':<24} {'train RMSE':>11} {'test RMSE':>16} {'thesis':>15} "
          f"{'test mean|r|':>12} {'test max|r|':>11} {'|e| RMS':>8} {'fit [ms]':>8} {'L':>5}")
    for k, v in sims.items():
        th = v["thesis_train_rmse_mm"]
        tt = v["thesis_test_rmse_mm"]
        thesis_txt = "" if th is None else f"{th:.4f}/{tt:.4f}" if tt is not None else f"{th:.4f}/  -   "
        hid = sorted(set(v["hidden"]))
        print(f"  {v['description']:<24} {v['train_rmse_mm']:11.4f} {v['test_rmse_mm']:9.4f}±{v['test_rmse_mm_std']:.4f}"
              f" {thesis_txt:>15} {v['test_mean_abs_mm']:12.4f} {v['test_max_abs_mm']:11.4f}"
              f" {v['target_rms_mm']:8.3f} {v['train_time_s'] * 1e3:8.2f} {'/'.join(map(str, hid)):>5}")
    print("  [mm]; mean over seeds, ± = standard deviation over seeds; |r| = |target - prediction| per test pose;")
    print("  '|e| RMS' = RMS of the target itself (what an uncompensated robot shows); thesis ΔZ test figure")
    print("  is printed as 0.1138, a copy of ΔY's, so none is given. Multi-output rows: RMS of the 3-D residual.")
    ratio = sims["dx"]["test_rmse_mm"] / sims["xyz"]["test_rmse_mm"]
    print(f"  XYZ -> (ΔX,ΔY,ΔZ) is {ratio:.0f}x better than ΔX from X (test RMSE).")
    for p in plots:
        print(f"  wrote {p}")
    return 0


def cmd_elm_train(args) -> int:
    from .. import io
    from ..elm import ELMClassifier, ELMRegressor, save

    t, X = io.read_elm_text(args.file)
    kw = dict(n_hidden=args.hidden, activation=args.activation, init=args.init, solver=args.solver,
              alpha=args.alpha, random_state=args.seed)
    est = (ELMRegressor if args.type == "regression" else ELMClassifier)(**kw)
    if args.type == "classification":  # labels are whole numbers: 1.9 is not class 1, 1e300 fits no int64
        bad = np.flatnonzero((t != np.round(t)) | (np.abs(t) > 2.0 ** 53))
        if bad.size:
            raise InputError(f"{args.file}: sample {bad[0] + 1}: label {t[bad[0]]:g} is not a whole number within "
                             "+-2^53 (classification labels are class numbers)")
    est.fit(X, t if args.type == "regression" else t.astype(np.int64))
    rep = est.fit_report_
    acc = rep.train_rmse if args.type == "regression" else rep.train_accuracy
    save(args.output, est, inputs=[f"x{i}" for i in range(X.shape[1])],
         outputs=["target"] if args.type == "regression" else [f"class_{c}" for c in est.classes_])
    print(f"TrainingTime = {rep.train_time_s:.6f} s")
    print(f"TrainingAccuracy = {acc:.6g}" + (" (RMSE)" if args.type == "regression" else " (correct rate)"))
    print(f"wrote {args.output}")
    return 0


def cmd_elm_predict(args) -> int:
    import time

    from .. import io
    from ..elm import load

    elm, meta = load(args.model)
    t, X = io.read_elm_text(args.file)
    if X.shape[1] != elm.n_inputs:
        raise InputError(f"{args.file}: {X.shape[1]} input columns, the model expects {elm.n_inputs}")
    t0 = time.perf_counter()
    Y = elm.predict(X)
    dt = time.perf_counter() - t0
    if elm.labels:
        classes = np.array([int(c.split("_", 1)[1]) for c in meta.outputs])
        pred = classes[np.argmax(Y, axis=1)]
        acc, kind = float(np.mean(pred == t)), "correct rate"
    else:
        pred = Y[:, 0]
        acc, kind = float(np.sqrt(np.mean((t - pred) ** 2))), "RMSE"
    if args.output:
        io.write_text_atomic(args.output, "".join(f"{v:.10g}\n" for v in pred))
    print(f"TestingTime = {dt:.6f} s")
    print(f"TestingAccuracy = {acc:.6g} ({kind})")
    return 0
