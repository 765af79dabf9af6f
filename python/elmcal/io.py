"""File helpers: atomic writes and the ELM text format of the thesis's appendix
(whitespace separated, first column the target, the other columns the inputs)."""
from __future__ import annotations

import contextlib
import os
import tempfile

import numpy as np

from .core import InputError


def _mode_for(path) -> int:
    """The permissions an ordinary write would give: the existing file's, else 0666 minus the umask."""
    try:
        return os.stat(path).st_mode & 0o7777
    except OSError:
        mask = os.umask(0)
        os.umask(mask)
        return 0o666 & ~mask


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside `path`; rename it onto `path` only if the
    block succeeds, so a failed write never leaves a half-written file."""
    path = os.fspath(path)
    d = os.path.dirname(os.path.abspath(path))
    try:
        fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=d)
    except OSError as e:
        raise InputError(f"cannot write '{path}': {e.strerror}") from None
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, _mode_for(path))  # mkstemp makes 0600; an output is an ordinary file
        os.replace(tmp, path)
    except BaseException as e:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(e, OSError):  # a full disk, a size limit, a read-only folder: named, the old file kept
            raise InputError(f"cannot write '{path}': {e.strerror or e}") from None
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
    lines = read_text(path, "ELM text file").split("\n")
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


def read_text(path, what="file") -> str:
    """A text file as UTF-8 (a byte-order mark is dropped). Bytes that are not UTF-8 are a named
    error (the line and the byte), not a UnicodeDecodeError; \\r\\n and \\r are read as \\n."""
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except OSError as e:
        raise InputError(f"cannot read {what} '{path}': {e.strerror}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = raw.count(b"\n", 0, e.start) + 1
        raise InputError(f"{path}: line {line}: byte 0x{raw[e.start]:02x} at offset {e.start} is not UTF-8 "
                         f"(save the {what} as UTF-8)") from None
    return text.replace("\r\n", "\n").replace("\r", "\n")


def is_calibration_file(path) -> bool:
    """True for a calibration file (format elmcal-calibration), false for another JSON
    (an elmcal-model file). \raises InputError when the file cannot be read."""
    try:
        with open(path, "rb") as f:
            text = f.read()
    except OSError as e:
        raise InputError(f"cannot open '{path}': {e.strerror}") from None
    return b'"elmcal-calibration"' in text  # JSON keys may come in any order
