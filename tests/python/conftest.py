from pathlib import Path

import numpy as np
import pytest

import elmcal
from elmcal import ipa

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
