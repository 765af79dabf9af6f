"""The figures of the calibration report (matplotlib, Agg), one PNG each, written atomically.

Each function takes the numbers gathered by elmcal.report.gather and returns the figure's entry
{"key", "title", "caption", "path"} or None when the data do not allow it (no harmonics, no
learned domain)."""
from __future__ import annotations

import os

import numpy as np

from elmcal.report.plots import _plt, _save

BEFORE, AFTER = "#c0504d", "#1f77b4"
#: Every file a figure may be written to (a new report removes those it does not write).
FIGURE_FILES = ("errors_histogram.png", "errors_per_pose.png", "errors_per_axis.png", "errors_workspace.png",
                "joint_errors.png", "domain_coverage.png")


def _entry(key, title, caption, path):
    return {"key": key, "title": title, "caption": caption, "path": path}


def histogram(g, out_dir):
    plt = _plt()
    b, a = np.linalg.norm(g["before_mm"], axis=1), np.linalg.norm(g["after_mm"], axis=1)
    fig, ax = plt.subplots(figsize=(7, 3.4))
    bins = np.linspace(0, max(b.max(), a.max()) * 1.02 + 1e-9, 40)
    ax.hist(b, bins=bins, alpha=0.6, color=BEFORE, label=f"before (mean {b.mean():.3f} mm)")
    ax.hist(a, bins=bins, alpha=0.6, color=AFTER, label=f"after (mean {a.mean():.3f} mm)")
    ax.set_xlabel("position error |e| [mm]")
    ax.set_ylabel("poses")
    ax.legend()
    ax.grid(alpha=0.3)
    p = _save(fig, os.path.join(out_dir, "errors_histogram.png"))
    return _entry("histogram", "Error before and after", "Distribution of the 3-D position error over the "
                  "validation poses.", p)


def per_pose(g, out_dir):
    plt = _plt()
    b, a = np.linalg.norm(g["before_mm"], axis=1), np.linalg.norm(g["after_mm"], axis=1)
    i = np.arange(1, len(a) + 1)
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ms = 3 if len(a) < 2000 else 1
    ax.plot(i, b, ".", ms=ms, color=BEFORE, label="before")
    inside = g["in_domain"]
    ax.plot(i[inside], a[inside], ".", ms=ms, color=AFTER, label="after")
    if (~inside).any():
        ax.plot(i[~inside], a[~inside], ".", ms=ms, color="#ff9f1c", label="after, outside the learned domain")
    ax.set_xlabel("validation pose")
    ax.set_ylabel("|e| [mm]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    p = _save(fig, os.path.join(out_dir, "errors_per_pose.png"))
    return _entry("per_pose", "Error per pose", "The 3-D error of every validation pose, in file order.", p)


def per_axis(g, out_dir):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.2))
    data, labels, colors = [], [], []
    for k, axis in enumerate("xyz"):
        for name, E, c in (("before", g["before_mm"], BEFORE), ("after", g["after_mm"], AFTER)):
            data.append(E[:, k])
            labels.append(f"{axis} {name}")
            colors.append(c)
    bp = ax.boxplot(data, patch_artist=True, showfliers=True, flierprops={"ms": 2})
    ax.set_xticks(range(1, len(labels) + 1))
    ax.set_xticklabels(labels, fontsize=8)  # (boxplot's labels= is tick_labels= since matplotlib 3.9)
    for patch, c in zip(bp["boxes"], colors):
        patch.set_facecolor(c)
        patch.set_alpha(0.5)
    ax.axhline(0, color="k", lw=0.6)
    ax.set_ylabel("error component [mm]")
    ax.grid(alpha=0.3, axis="y")
    p = _save(fig, os.path.join(out_dir, "errors_per_axis.png"))
    return _entry("per_axis", "Error per axis", "Components of e = measured - predicted along x, y, z of the "
                  f"{g['frame']} frame: a bias shows as a box off zero.", p)


def workspace(g, out_dir):
    plt = _plt()
    P = g["data"].get("measured_mm")
    if P is None or len(P) != len(g["after_mm"]):
        return None
    a = np.linalg.norm(g["after_mm"], axis=1)
    fig, axs = plt.subplots(1, 2, figsize=(9, 3.8))
    for ax, (i, j, name) in zip(axs, ((0, 1, "XY"), (0, 2, "XZ"))):
        sc = ax.scatter(P[:, i], P[:, j], c=a, s=10, cmap="viridis", vmin=0, vmax=max(a.max(), 1e-9))
        ax.set_xlabel(f"{'xyz'[i]} [mm]")
        ax.set_ylabel(f"{'xyz'[j]} [mm]")
        ax.set_title(f"{name} plane", fontsize=9)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    fig.colorbar(sc, ax=axs, label="|e| after [mm]")
    p = _save(fig, os.path.join(out_dir, "errors_workspace.png"))
    return _entry("workspace", "Error over the workspace", f"Measured points ({g['frame']} frame) coloured by "
                  "the error left after the calibration.", p)


def joint_curves(g, out_dir):
    curves = g["joint_curves"]
    if not curves:
        return None
    plt = _plt()
    fig, axs = plt.subplots(len(curves), 1, figsize=(7, 1.8 * len(curves) + 0.6), squeeze=False,
                            constrained_layout=True)
    for ax, (name, q, d, (lo, hi), m) in zip(axs[:, 0], curves):
        ax.plot(q, d, lw=1)
        ax.axvspan(lo, hi, color="0.9", zorder=0, label="fitted range")
        ax.set_ylabel("dq [mdeg]", fontsize=8)
        ax.text(0.01, 0.95, name, transform=ax.transAxes, fontsize=8, va="top",
                bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})
        ax.tick_params(labelsize=8)
        ax.grid(alpha=0.3)
    axs[-1, 0].set_xlabel("joint angle q [deg]")
    p = _save(fig, os.path.join(out_dir, "joint_errors.png"))
    return _entry("joint_errors", "Joint errors dq_j(q_j)", "The per-joint error series (gears, encoders): the "
                  "correction added to each joint angle, over its fitted range (shaded) and margin (clamped "
                  "beyond).", p)


def domain(g, out_dir):
    plt = _plt()
    rows = []
    if g["domain"] is not None:
        names, lo, hi, V = g["domain"]
        rows += [(n, lo[k], hi[k], V[:, k]) for k, n in enumerate(names)]
    if not rows:
        Q = None if g["data"].get("joints") is None else np.degrees(g["data"]["joints"])  # harmonic joints: rotations
        for name, q, _, (lo, hi), m in g["joint_curves"]:
            k = list(g["cal"].nominal.joint_names).index(name)
            if Q is not None:
                rows.append((name, lo - m, hi + m, np.asarray(Q)[:, k]))
    if not rows:
        return None
    fig, ax = plt.subplots(figsize=(7, 0.45 * len(rows) + 1.0))
    for r, (n, lo, hi, v) in enumerate(rows):
        span = max(hi - lo, 1e-9)
        ax.barh(r, 1.0, left=0.0, height=0.5, color="0.85")
        x = (v - lo) / span
        inside = (x >= 0) & (x <= 1)
        ax.plot(x[inside], np.full(inside.sum(), r), "|", color=AFTER, ms=9)
        ax.plot(x[~inside], np.full((~inside).sum(), r), "|", color=BEFORE, ms=9)
    ax.set_yticks(range(len(rows)))
    ax.set_yticklabels([f"{n} [{lo:.4g}, {hi:.4g}]" for n, lo, hi, _ in rows], fontsize=8)
    ax.axvline(0, color="k", lw=0.5)
    ax.axvline(1, color="k", lw=0.5)
    ax.set_xlabel("position in the calibration's range (0 = lower, 1 = upper); red: outside")
    p = _save(fig, os.path.join(out_dir, "domain_coverage.png"))
    return _entry("domain", "Validation poses in the calibration's domain", f"{g['in_domain'].mean() * 100:.0f} % "
                  "of the validation poses lie inside the domain of the learned parts; outside it they are "
                  "compensated without them (never extrapolated).", p)


def all_figures(g, out_dir) -> list:
    figs = [f(g, out_dir) for f in (histogram, per_pose, per_axis, workspace, joint_curves, domain)]
    return [f for f in figs if f is not None]
