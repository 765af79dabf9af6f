"""PNG figures (matplotlib, Agg backend), each written atomically."""
from __future__ import annotations

import os

import numpy as np

from elmcal.io import atomic_path


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    # every text as text: names come from files (a URDF joint named "$x^$" is no formula, and a
    # mathtext parse error after a calibration's whole fit lost it)
    matplotlib.rcParams["text.parse_math"] = False
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path):
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    _plt().close(fig)
    return path


def thesis_plots(res: dict, folder) -> list[str]:
    """Figures 20-23 of the thesis (|validation - prediction| per test instance) for
    ΔX, ΔY, ΔZ and |e|, and the error before/after the XYZ -> ΔXYZ model."""
    plt = _plt()
    os.makedirs(folder, exist_ok=True)
    first = res["_first"]
    sims = res["simulations"]
    out = []
    names = {"dx": ("fig20_dx.png", "ΔX from X"), "dy": ("fig21_dy.png", "ΔY from Y"),
             "dz": ("fig22_dz.png", "ΔZ from Z"), "abs": ("fig23_abs.png", "|e| from XYZ")}
    for key, (fname, title) in names.items():
        r = first[key]["abs_test_residual_mm"]
        fig, ax = plt.subplots(figsize=(7, 3.2))
        ax.plot(np.arange(1, len(r) + 1), r, lw=0.9)
        ax.set_xlabel("test instance")
        ax.set_ylabel("|validation − prediction| [mm]")
        ax.set_title(f"{title}: 20 sigmoid neurons, huang/pinv, seed {res['first_seed']} "
                     f"(test RMSE {first[key]['test_rmse_mm']:.4f} mm; thesis "
                     f"{sims[key]['thesis_test_rmse_mm'] if sims[key]['thesis_test_rmse_mm'] else '–'})", fontsize=9)
        ax.grid(alpha=0.3)
        out.append(_save(fig, os.path.join(folder, fname)))
    fig, ax = plt.subplots(figsize=(7, 3.6))
    before = first["xyz"]["abs_test_before_mm"]
    bins = np.logspace(-5, np.log10(before.max() * 1.2), 50)
    ax.hist(before, bins=bins, alpha=0.6, label=f"before: |e| (mean {before.mean():.3f} mm)")
    for key, label in (("xyz", "after XYZ → ΔXYZ"), ("joints", "after joints → ΔXYZ")):
        a = first[key]["abs_test_residual_mm"]
        ax.hist(a, bins=bins, alpha=0.6, label=f"{label}: |e − ê| (mean {a.mean():.4f} mm)")
    ax.set_xscale("log")
    ax.set_xlabel("position error on the test poses [mm]")
    ax.set_ylabel("poses")
    ax.set_title("Error before and after the learned correction (prediction residual)", fontsize=9)
    ax.legend(fontsize=8)
    out.append(_save(fig, os.path.join(folder, "before_after.png")))
    return out


def validation_plot(res: dict, path, title: str) -> str:
    """Pre/post error of a Krypton-protocol validation, per validation pose."""
    plt = _plt()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    pre, post = res["_pre_mm"], res["_post_mm"]
    fig, ax = plt.subplots(figsize=(7, 3.4))
    k = np.arange(1, len(pre) + 1)
    ax.semilogy(k, pre, "o-", ms=3, lw=0.8, label=f"pre (nominal commands): mean {pre.mean():.3f} mm")
    ax.semilogy(k, post, "o-", ms=3, lw=0.8, label=f"post (compensated, measured again): mean {post.mean():.4f} mm")
    ax.set_xlabel("validation pose")
    ax.set_ylabel("|measured − target| [mm]")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return _save(fig, path)
