"""COMAU PDL2 conventions: POS values (mm, ZYZ degrees), cnfg strings and the
$BASE / $UFRAME / $TOOL composition. The arithmetic lives in the C++ core."""
from __future__ import annotations

import numpy as np

from elmcal.core import InputError
from elmcal.io import parse_number
from elmcal.core import comau_native as _native

Config, Frames = _native.Config, _native.Frames
format_cnfg, matrix_to_zyz, parse_cnfg = _native.format_cnfg, _native.matrix_to_zyz, _native.parse_cnfg
pos_to_transform, transform_to_pos = _native.pos_to_transform, _native.transform_to_pos
turn_of, zyz_to_matrix = _native.turn_of, _native.zyz_to_matrix

__all__ = [
    "Config", "Frames", "format_cnfg", "frames", "matrix_to_zyz", "parse_cnfg", "parse_pos",
    "pos_to_transform", "transform_to_pos", "turn_of", "zyz_to_matrix", "THESIS_UFRAME",
]

#: The thesis's $UFRAME = POS(0, 0, 0, 0, 0, 30, ''): +30 deg about Z.
THESIS_UFRAME = (0.0, 0.0, 0.0, 0.0, 0.0, 30.0)


def parse_pos(text: str, what: str = "POS") -> tuple[float, ...]:
    """Parse ``"X,Y,Z,E1,E2,E3"`` (mm, deg) into six floats; names the bad field."""
    parts = text.replace(" ", "").split(",")
    if len(parts) != 6:
        raise InputError(f"{what}: expected 6 comma-separated values X,Y,Z,E1,E2,E3, got {len(parts)} in '{text}'")
    return tuple(parse_number(p, f"{what}: {name} = ") for name, p in zip(("X", "Y", "Z", "E1", "E2", "E3"), parts))


def frames(base=None, uframe=None, tool=None) -> Frames:
    """Frames from POS tuples (mm, deg); None means identity."""
    eye = np.eye(4)
    return Frames(
        base=eye if base is None else pos_to_transform(*base),
        uframe=eye if uframe is None else pos_to_transform(*uframe),
        tool=eye if tool is None else pos_to_transform(*tool),
    )
