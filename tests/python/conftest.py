import hashlib
from concurrent.futures import ThreadPoolExecutor
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import elmcal
from elmcal.data import ipa

#: The IPA UR10 data beside the checkout (CI has a copy of shared/ there).
IPA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "ipa_ur10_landgraf2021"


@pytest.fixture(scope="session")
def ns12():
    return elmcal.load_robot("ns12-185")


@pytest.fixture()
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def ipa_series(tmp_path_factory):
    """Series A and B of the IPA data converted to elmcal CSVs: (folder, {"A": path, "B": path})."""
    if not IPA.exists():
        pytest.skip(f"IPA data not found at {IPA}")
    d = tmp_path_factory.mktemp("ipa")
    out = {}
    for s, f in (("A", "Series_A/measurements_grid.csv"), ("B", "Series_B/measurements_joint_configurations.csv")):
        ipa.convert(IPA / f, d / f"{s}.csv")
        out[s] = d / f"{s}.csv"
    return d, out


def preset_on_prismatic(preset, path, name, joint, root, carriage, axis, upper_m, origin, mount, mount_xyz,
                        velocity):
    """A preset's URDF (its root link base_link) on a prismatic joint, written to `path`: root -> joint
    (along `axis`, 0..upper_m, at `origin`) -> carriage -> fixed `mount` (at `mount_xyz`) -> base_link."""
    text = Path(elmcal.preset_path(preset)).read_text()
    head, body = text.split('<link name="base_link"/>', 1)
    xyz = lambda v: " ".join(f"{c:g}" for c in v)
    slide = (f'<link name="{root}"/><link name="{carriage}"/><link name="base_link"/>'
             f'<joint name="{joint}" type="prismatic"><parent link="{root}"/><child link="{carriage}"/>'
             f'<origin xyz="{xyz(origin)}" rpy="0 0 0"/><axis xyz="{xyz(axis)}"/>'
             f'<limit lower="0" upper="{upper_m:g}" effort="1000" velocity="{velocity:g}"/></joint>'
             f'<joint name="{mount}" type="fixed"><parent link="{carriage}"/><child link="base_link"/>'
             f'<origin xyz="{xyz(mount_xyz)}" rpy="0 0 0"/></joint>')
    path.write_text(head.replace(f'<robot name="{preset}">', f'<robot name="{name}">') + slide + body)
    return path


def run_cli(*args, **kw):
    """`elmcal ARGS` in a subprocess (text output captured)."""
    return subprocess.run([sys.executable, "-m", "elmcal", *map(str, args)], capture_output=True, text=True, **kw)


#: Where the expensive real-data calibrations are kept between runs and shared by the xdist workers.
CACHE = Path(os.environ.get("ELMCAL_TEST_CACHE", Path(__file__).resolve().parents[2] / "build" / "test-cache"))


def _build_key(*files) -> str:
    """What a cached result depends on: the core's build, the Python package's sources and the data."""
    import elmcal._core as core_module

    h = hashlib.sha256()
    pkg = Path(elmcal.__file__).parent
    for f in [Path(core_module.__file__), *sorted(pkg.rglob("*.py")), *map(Path, files)]:
        st = f.stat()
        h.update(f"{f}:{st.st_size}:{st.st_mtime_ns}".encode())
    return h.hexdigest()[:16]


@pytest.fixture(scope="session")
def ipa_calibrated(ipa_series):
    """`elmcal calibrate` on Series A and B (every candidate, and kinematic alone) as a user runs it,
    --json, B with --report: {(series, "cal"|"kin"): (calibration file, completed process)}. Computed once
    per build of the package and shared by every test and xdist worker (build/test-cache, under a lock)."""
    import fcntl
    import pickle

    _, files = ipa_series
    folder = CACHE / ("ipa-" + _build_key(files["A"], files["B"]))
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        done = folder / "runs.pickle"
        if not done.exists():
            jobs = {}
            for s in ("A", "B"):
                for name, extra in (("cal", []), ("kin", ["--candidates", "kinematic"])):
                    if s == "B" and name == "cal":
                        extra = ["--report", folder / "reportB"]
                    jobs[(s, name)] = (folder / f"{name}{s}.json", extra)
            runs = {}
            with ThreadPoolExecutor(2) as pool:  # two at a time: the machine's two cores
                futures = {k: pool.submit(run_cli, "calibrate", files[k[0]], "--robot", "ur10", "--tool-start", "0,0,109",
                                          "-o", out, "--json", *extra) for k, (out, extra) in jobs.items()}
                for k, f in futures.items():
                    p = f.result()
                    assert p.returncode == 0, p.stderr
                    runs[k] = (str(jobs[k][0]), p)
            done.with_suffix(".tmp").write_bytes(pickle.dumps(runs))
            done.with_suffix(".tmp").replace(done)
        return pickle.loads(done.read_bytes())
