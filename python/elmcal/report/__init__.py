"""The calibration report: one self-contained HTML page (figures embedded, opens offline) and its
PNGs, for a calibration file and a validation set -- what a calibration engineer hands over.

Contents: the key figures (error before and after, mean / RMS / p95 / max [mm]), error
histograms, the error per pose and per axis, the error over the workspace (XY and XZ maps), the
cross-validation table that chose the model, the identified parameters with their standard errors
and strongest correlations, the ones that could not be identified and why, the joint-error curves
dq_j(q_j), the validation poses against the calibration's domain, ISO 9283 AP/RP where the set
repeats poses, and where it all came from (data, robot, tool, software version).

    elmcal.report.write(calibration_path, data_path, out_dir)  ->  ReportFiles
"""
from __future__ import annotations

import base64
import datetime as _dt
import json
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from elmcal import __version__, core
from elmcal import calibration as C
from elmcal.calibration import evaluation as E
from elmcal.data import measurements as M
from elmcal.io import signals_deferred, write_text_atomic
from elmcal.calibration.stats import error_stats, iso9283_ap_rp


#: The page and figure files of a report.
HTML_NAME = "report.html"


@dataclass
class ReportFiles:
    """What write() wrote: the HTML page, the PNGs, and the key numbers it shows."""
    html: str
    figures: list = field(default_factory=list)
    summary: dict = field(default_factory=dict)


def iso9283_repeats(joints, before_mm, after_mm, min_repeats=3) -> list:
    """ISO 9283 AP and RP [mm] for every pose the set repeats (the same joints, to 1e-3 deg):
    AP = |mean error|, RP = mean(l) + 3 s(l), l the distances of the measured points from their
    barycentre (RP does not depend on the calibration)."""
    if joints is None or len(joints) == 0:
        return []
    keys = [tuple(np.round(q, 3)) for q in np.asarray(joints, float)]
    groups = {}
    for i, k in enumerate(keys):
        groups.setdefault(k, []).append(i)
    rows = []
    for k, idx in groups.items():
        if len(idx) < min_repeats:
            continue
        ap_before, rp = iso9283_ap_rp(before_mm[idx])  # measured minus a fixed command: the same spread
        ap_after, _ = iso9283_ap_rp(after_mm[idx])
        rows.append({"pose": f"J({', '.join(f'{v:.1f}' for v in k)})", "n": len(idx),
                     "AP_before_mm": ap_before, "AP_after_mm": ap_after, "RP_mm": rp})
    return rows


def _stats_rows(report: dict, key: str, chosen: str) -> list:
    return [{"model": k, "chosen": k == chosen, **v} for k, v in (report.get(key) or {}).items()]


def _domain_columns(file_json: dict, data: dict):
    """(names, lower, upper, values (n x k)) of the learned residual's domain, or None."""
    res = file_json.get("residual") or {}
    dom = res.get("domain")
    if not dom:
        return None
    lower, upper = np.asarray(dom["lower"], float), np.asarray(dom["upper"], float)
    # The domain spans the domain inputs (every joint, or the point), not only the joints the
    # learned part reads: one row per domain input.
    if res.get("domain_inputs", res.get("inputs")) == "joints_deg":
        names = [f"j{i + 1}_deg" for i in range(len(lower))]
    else:
        names = list(M.XYZ)
    if len(names) != len(lower):
        return None
    cols = {f"j{i + 1}_deg": ("joints", i) for i in range(len(lower))}
    cols.update({n: ("xyz_mm", i) for i, n in enumerate(M.XYZ)})
    vals = []
    for n in names:
        key, i = cols.get(n, (None, None))
        if key is None or data.get(key) is None:
            return None
        # the residual's joint inputs are the joints' radians in degrees (the core's inputs)
        vals.append(np.asarray(data[key])[:, i] * (180.0 / np.pi if key == "joints" else 1.0))
    return names, lower, upper, np.column_stack(vals)


def _joint_curves(cal):
    """Per harmonic joint: (name, q_deg grid, dq_mdeg, fitted range deg, margin deg)."""
    je = cal.joint_errors
    if je.empty:
        return []
    names = cal.nominal.joint_names
    out = []
    for j, h in enumerate(je.joints):
        if h.harmonics < 0:
            continue
        lo, hi = np.degrees(h.lower_rad), np.degrees(h.upper_rad)
        m = np.degrees(je.margin_rad)
        q = np.linspace(lo - m, hi + m, 600)
        Q = np.zeros((len(q), cal.dof))
        Q[:, j] = np.radians(q)
        D, _ = je.delta(Q, core.DomainPolicy.clamp)
        out.append((names[j], q, np.degrees(np.asarray(D)[:, j]) * 1000.0, (lo, hi), m))
    return out


def gather(model, data: dict, data_path="data", reregister=0, mask=None, force=False) -> dict:
    """Everything the report shows, as numbers (no figures yet). `model`: a Calibration (what
    calibrate holds in memory) or the path of a calibration or model file."""
    cal = model if isinstance(model, core.Calibration) else E.load_model(model)
    calibration_path = getattr(cal, "_path", None) or (model if not isinstance(model, core.Calibration) else "(in memory)")
    if cal is None:
        raise core.InputError(f"{model}: an elmcal-model file of elmcal 0.1 has no report: evaluate it instead, or "
                              "re-run elmcal fit to write a calibration file")
    fj = json.loads(cal.to_json())  # the calibration in memory, as the core writes it (no file read back)
    rep = fj.get("report", {})
    sub = data if mask is None else M.select_rows(data, mask)
    ev = E.errors_of(cal, sub, data_path, reregister, force=force)
    evd = M.select_rows(sub, ev["evaluated"])
    before, after = np.asarray(ev["before_mm"]), np.asarray(ev["after_mm"])  # both on the evaluated poses
    params = C.report_parameters(cal)
    ident = rep.get("identification") or {}
    return {
        "cal": cal, "file": fj, "report": rep, "data": evd, "frame": ev["frame"],
        "before_mm": before, "after_mm": after, "in_domain": np.asarray(ev["in_domain"], bool),
        "before": error_stats(before), "after": error_stats(after),
        "reregistered_on": ev.get("reregistered_on", 0), "before_is": ev["before_is"],
        # the three words, each with one meaning: as measured, nominal (registered), calibrated (= after)
        "as_measured": error_stats(ev["as_measured_mm"]) if "as_measured_mm" in ev else
        error_stats(before) if ev["before_is"].startswith("as measured") else None,
        # (a calibration's own baseline first: registered as the calibrated model was, on the same poses)
        "nominal_registered": error_stats(before) if ev["before_is"].startswith("the nominal robot registered") else
        error_stats(ev["nominal_registered_mm"]) if "nominal_registered_mm" in ev else None,
        "coverage": ev.get("coverage"),
        "points": [], "orientation": None, **E.body_stats(ev),  # beyond point 1, where the file and the calibration have them
        "cv": _stats_rows(rep, "cv", rep.get("chosen")), "holdout": _stats_rows(rep, "holdout", rep.get("chosen")),
        "identified": [p for p in params if p["identified"]],
        "unidentified": [p for p in params if not p["identified"]],
        "identification": ident, "correlations": ident.get("correlations", []),
        "joint_curves": _joint_curves(cal), "domain": _domain_columns(fj, evd),
        "iso": iso9283_repeats(None if evd.get("joints") is None else M.to_file_units(evd["joints"], evd["joint_units"]),
                               before, after),
        "source": {"calibration": str(calibration_path), "data": str(data_path),
                   "robot": "no robot (relative to the file's nominal points)" if cal.robot_free else cal.nominal.name,
                   "urdf_digest": cal.nominal_urdf_digest, "kind": cal.kind,
                   "tool_mm": [float(v) for v in cal.T_tip_tool[:3, 3] * 1000.0],
                   "tool_found_mm": rep.get("tool_point_mm"), "tool_std_mm": rep.get("tool_point_std_mm"),
                   "calibration_data": rep.get("data"), "created": fj.get("created"),
                   "measurements": rep.get("measurements"),
                   "software": f"elmcal {__version__}",
                   "report_created": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")},
    }


def _embed(path: str) -> str:
    return "data:image/png;base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")


def write(model, data_path, out_dir, reregister=0, mask=None, title=None, data=None, force=False) -> ReportFiles:
    """Write the report of a calibration on a validation set into out_dir (an existing folder):
    report.html (self-contained) and one PNG per figure. `mask` restricts the set to some poses
    (calibrate --report: the held-out ones); `data` is the measurement dict if already read."""
    from elmcal.core import InputError

    if not os.path.isdir(out_dir):
        raise InputError(f"report folder '{out_dir}' does not exist")
    data = M.read(data_path) if data is None else data
    g = gather(model, data, data_path, reregister, mask, force)
    # The report is written as one unit: every file into a scratch folder first; only when all of
    # them are made do they replace the old report's (a report without a figure removes the old one).
    with signals_deferred():  # a kill lands before the report or after it
        figs = _write_unit(g, out_dir, title)
    page = os.path.join(out_dir, HTML_NAME)
    figures = [os.path.join(out_dir, os.path.basename(f["path"])) for f in figs]
    summary = {"n": int(len(g["after_mm"])), "before": g["before"], "after": g["after"],
               "as_measured": g["as_measured"], "nominal_registered": g["nominal_registered"],
               "in_domain_fraction": float(g["in_domain"].mean()) if len(g["in_domain"]) else 0.0,
               "points": g["points"], "orientation": g["orientation"],
               "chosen": g["report"].get("chosen", g["source"]["kind"])}
    return ReportFiles(html=page, figures=figures, summary=summary)


def _write_unit(g, out_dir, title) -> list:
    """The page and figures into a scratch folder, then over the old report's (see write)."""
    from elmcal.report import figures as F
    from elmcal.core import InputError

    try:
        scratch = tempfile.mkdtemp(prefix=".elmcal-report-", dir=out_dir)
    except OSError as e:
        raise InputError(f"cannot write into the report folder '{out_dir}': {e.strerror}") from None
    try:
        figs = F.all_figures(g, scratch)
        html = render(g, figs, title or f"Calibration report: {g['source']['robot']} ({g['source']['kind']})")
        write_text_atomic(os.path.join(scratch, HTML_NAME), html)
        made = {os.path.basename(f["path"]) for f in figs} | {HTML_NAME}
        for name in F.FIGURE_FILES:  # the old report's figures this one does not have
            if name not in made and os.path.isfile(os.path.join(out_dir, name)):
                os.remove(os.path.join(out_dir, name))
        for name in sorted(made - {HTML_NAME}) + [HTML_NAME]:  # the page last: it names the figures
            os.replace(os.path.join(scratch, name), os.path.join(out_dir, name))
    except OSError as e:
        raise InputError(f"cannot write the report into '{out_dir}': {e.strerror or e} (the old report, if any, "
                         "is kept)") from None
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return figs


def render(g: dict, figs: list, title: str) -> str:
    """The HTML page (Jinja2 template report.html.j2, autoescaped), figures embedded."""
    import jinja2

    env = jinja2.Environment(loader=jinja2.PackageLoader("elmcal.report", "templates"),
                             autoescape=jinja2.select_autoescape(["html", "j2"]), undefined=jinja2.StrictUndefined,
                             trim_blocks=True, lstrip_blocks=True)
    env.filters["mm"] = lambda v, nd=4: "–" if v is None else f"{v:.{nd}f}"
    env.filters["g"] = lambda v: f"{v:.4g}"
    figures = [dict(f, src=_embed(f["path"])) for f in figs]
    return env.get_template("report.html.j2").render(
        title=title, g=g, figures=figures, src=g["source"], ident=g["identification"],
        n_eval=len(g["after_mm"]), in_domain=float(g["in_domain"].mean()) if len(g["in_domain"]) else 0.0)
