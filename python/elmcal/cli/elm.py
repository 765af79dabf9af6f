"""`thesis`, `elm train`, `elm predict`: the thesis's ELM commands."""
from __future__ import annotations


import numpy as np

from elmcal import InputError, core
from elmcal.cli._args import add_output_flags, emit, hidden_arg, int_in, progress


def register(sub) -> None:
    """The parsers of thesis, elm train and elm predict."""
    p = sub.add_parser("thesis", help="the thesis's simulations (NS 12-1.85 twin) and the models it should have used",
                       description="The thesis's four ELM simulations and two multi-output models, each averaged "
                                   "over --seeds datasets and weight draws, next to the thesis's figures [mm].")
    p.add_argument("--seeds", type=int_in(1, 10000, "--seeds"), default=20,
                   help="datasets and weight draws to average over (default 20)")
    p.add_argument("--plots", metavar="DIR", help="write the analogues of figures 20-23 and a before/after plot "
                   "(PNG) into this existing folder (default: no plots)")
    add_output_flags(p, quiet=True)
    p.set_defaults(func=cmd_thesis)

    pe = sub.add_parser("elm", help="the thesis's elm_train / elm_predict on its text format",
                        description="ELM training and prediction on the thesis's text format: whitespace-separated "
                                    "numbers, one sample per line, the target first, then the inputs.")
    esub = pe.add_subparsers(dest="elm_command", required=True, metavar="{train,predict}")
    p = esub.add_parser("train", help="train on FILE, print the training time and accuracy",
                        description="Train an ELM on FILE (first column the target, the rest the inputs) and write "
                                    "it as an elmcal-model JSON file.")
    p.add_argument("file", help="training samples: target then inputs per line, whitespace separated")
    p.add_argument("--type", choices=["regression", "classification"], default="regression",
                   help="regression (targets are numbers) or classification (targets are whole-number labels); "
                        "default regression")
    d = core.ElmOptions()  # the C++ defaults
    p.add_argument("--hidden", type=hidden_arg("--hidden"), default=d.hidden,
                   help=f"hidden neurons, or 'auto' (size and --alpha chosen by leave-one-out); default {d.hidden}")
    p.add_argument("--activation", default=core.name_of(d.activation), choices=["sig", "sin", "hardlim", "tanh", "rbf"],
                   help=f"hidden activation; default {core.name_of(d.activation)}")
    p.add_argument("--init", default=core.name_of(d.init), choices=["huang", "standardized"],
                   help="random input weights: huang (uniform [-1, 1], as the thesis) or standardized "
                        f"(inputs scaled to unit range first); default {core.name_of(d.init)}")
    p.add_argument("--solver", default=core.name_of(d.solver), choices=["cod", "ridge"],
                   help="output weights: cod (Moore-Penrose, as the thesis's pinv) or ridge; "
                        f"default {core.name_of(d.solver)}")
    p.add_argument("--alpha", type=float, default=d.alpha,
                   help=f"ridge regularisation (with --solver ridge), dimensionless; default {d.alpha:g}")
    p.add_argument("--seed", type=int_in(0, 2**63 - 1, "--seed"), default=d.seed,
                   help=f"seed of the random hidden weights; default {d.seed}")
    p.add_argument("-o", "--output", required=True, metavar="MODEL", help="the model file to write (JSON)")
    add_output_flags(p)
    p.set_defaults(func=cmd_elm_train)
    p = esub.add_parser("predict", help="predict FILE with MODEL, print the time and accuracy",
                        description="Predict the samples of FILE (same format as for train) with MODEL and "
                                    "print the testing time and accuracy (RMSE, or correct rate).")
    p.add_argument("model", help="a model file of elm train")
    p.add_argument("file", help="samples: target then inputs per line, whitespace separated")
    p.add_argument("-o", "--output", metavar="OUT", help="also write one prediction per line here (default: none)")
    add_output_flags(p)
    p.set_defaults(func=cmd_elm_predict)

def cmd_thesis(args) -> int:
    from elmcal.twin import thesis

    if args.seeds < 1:
        raise InputError(f"--seeds must be at least 1, got {args.seeds}")
    with progress(args, "thesis study") as show:
        res = thesis.study(args.seeds, progress=show)
    plots = []
    if args.plots:
        from elmcal.report import plots as P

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
    from elmcal import io
    from elmcal.calibration.elm import ELMClassifier, ELMRegressor, save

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
    if args.json:
        emit({"training_time_s": rep.train_time_s, "training_accuracy": float(acc),
              "accuracy_kind": "rmse" if args.type == "regression" else "correct_rate", "hidden": int(est.hidden_),
              "n": int(len(t)), "output": args.output})
        return 0
    print(f"TrainingTime = {rep.train_time_s:.6f} s")
    print(f"TrainingAccuracy = {acc:.6g}" + (" (RMSE)" if args.type == "regression" else " (correct rate)"))
    print(f"wrote {args.output}")
    return 0


def cmd_elm_predict(args) -> int:
    import time

    from elmcal import io
    from elmcal.calibration.elm import load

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
    if args.json:
        emit({"testing_time_s": dt, "testing_accuracy": acc, "accuracy_kind": kind.replace(" ", "_").replace("RMSE", "rmse"),
              "n": int(len(t)), "output": args.output})
        return 0
    print(f"TestingTime = {dt:.6f} s")
    print(f"TestingAccuracy = {acc:.6g} ({kind})")
    return 0
