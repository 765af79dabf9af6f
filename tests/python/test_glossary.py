"""One concept, one name (docs/glossary.md): the spellings this project retired do not come back
in the code, the command line or the file keys; the README is a map of at most 300 lines that
links every document; no Python module edits a calibration file."""
import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: retired spelling -> what replaced it
RETIRED = {
    r"\bT_world_frame\b": "Compensator::T_base_targets, T_world_uframe",
    r"\bhas_robot\b": "(every compensator has its robot)",
    r"\bLAMBDA_GRID\b": "alpha",
    r"elmcal-ik\b": "(no such tool)",
    r"\bSTATUS_NAMES\b": "core.comp_status_name",
    r"\b_first_seed\b|\bfirst_seed\(": "CompensationStream / Compensator::seed_for",
    r"\bsave_with_report\b": "Calibration::save (the core writes the report)",
    r"\bcalibrate_with_holdout\b": "CalibrateOptions::holdout_every",
    r"\bp_tip0_mm\b": "tool_start_mm",
    r"from \.+workflow import|import workflow as W": "the rooms: cell, simulation, error_models, compensation, ...",
    r"\breport_dict\b": "CalibrateReport::to_json",
}


def tracked(*patterns):
    out = subprocess.run(["git", "ls-files", *patterns], cwd=ROOT, capture_output=True, text=True).stdout.split()
    return [ROOT / f for f in out if (ROOT / f).is_file()]


def test_retired_spellings_do_not_come_back():
    files = [f for f in tracked("cpp", "python", "benchmarks", "examples", "tests", "Makefile", "CMakeLists.txt")
             if f.suffix in (".py", ".cpp", ".hpp", ".txt", ".in", "") and f.name != "test_glossary.py"
             and "corpus" not in f.parts]
    hits = []
    for f in files:
        text = f.read_text(errors="replace")
        for pat, instead in RETIRED.items():
            for m in re.finditer(pat, text):
                line = text.count("\n", 0, m.start()) + 1
                hits.append(f"{f.relative_to(ROOT)}:{line}: '{m.group(0)}' (use {instead})")
    assert not hits, "\n".join(hits)


def test_the_readme_is_a_map_that_links_every_document():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 300
    for doc in sorted((ROOT / "docs").glob("*.md")):
        assert f"docs/{doc.name}" in readme, f"README does not link docs/{doc.name}"
    for name in ("CHANGELOG.md", "DEVELOPERS.md"):
        assert name in readme


def test_no_python_module_edits_a_calibration_file():
    """The core makes and writes the file (Calibration::save); Python only reads what it says."""
    for f in (ROOT / "python" / "elmcal").rglob("*.py"):
        text = f.read_text()
        assert not re.search(r"json\.loads\([^)]*to_json\(\)\)\s*\n[^\n]*\[\"(report|kinematics|registration)\"\]\s*=", text), f
        assert "write_text_atomic(path, json.dumps(d" not in text, f
