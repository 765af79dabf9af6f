"""File helpers: atomic writes and the ELM text format of the thesis's appendix
(whitespace separated, first column the target, the other columns the inputs)."""
from __future__ import annotations

import contextlib
import os
import tempfile

import numpy as np

from .core import InputError


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside `path`; rename it onto `path` only if the
    block succeeds, so a failed write never leaves a half-written file."""
    path = os.fspath(path)
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=d)
    os.close(fd)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_text_atomic(path, text: str):
    with atomic_path(path) as tmp:
        with open(tmp, "w") as f:
            f.write(text)


def parse_number(token: str, where: str) -> float:
    """A finite float from text; the error names `where` and the token."""
    try:
        v = float(token)
    except ValueError:
        raise InputError(f"{where}'{token}' is not a number") from None
    if not np.isfinite(v):
        raise InputError(f"{where}'{token}' is not finite")
    return v


def read_elm_text(path):
    """(targets (N,), inputs (N, d)) from a whitespace text file; errors name the line."""
    try:
        with open(path) as f:
            lines = f.readlines()
    except OSError as e:
        raise InputError(f"cannot read '{path}': {e.strerror}") from None
    rows, width = [], None
    for no, line in enumerate(lines, 1):
        s = line.split("#", 1)[0].strip()
        if not s:
            continue
        vals = [parse_number(tok, f"{path}: line {no}: ") for tok in s.split()]
        if width is None:
            width = len(vals)
            if width < 2:
                raise InputError(f"{path}: line {no}: need a target and at least one input, got {width} column")
        elif len(vals) != width:
            raise InputError(f"{path}: line {no}: {len(vals)} columns, the first data line has {width}")
        rows.append(vals)
    if not rows:
        raise InputError(f"{path}: no data lines")
    a = np.array(rows)
    return a[:, 0], a[:, 1:]


def is_calibration_file(path) -> bool:
    """True for a calibration file (format elmcal-calibration), false for another JSON
    (an elmcal-model file). \raises InputError when the file cannot be read."""
    try:
        with open(path, "rb") as f:
            text = f.read()
    except OSError as e:
        raise InputError(f"cannot open '{path}': {e.strerror}") from None
    return b'"elmcal-calibration"' in text  # JSON keys may come in any order
