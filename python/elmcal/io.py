"""File helpers: atomic writes and the ELM text format of the thesis's appendix
(whitespace separated, first column the target, the other columns the inputs)."""
from __future__ import annotations

import contextlib
import os
import re
import signal
import tempfile

import numpy as np

from elmcal.core import InputError


def write_bytes_atomic(path, data: bytes, what="file"):
    """The core's one file writer (elmcal::AtomicFile): a regular file is replaced as one unit (a
    temporary file beside it, then a rename: a failure keeps the old one), a symlink's target
    likewise, a device or FIFO written through; a full disk or a size limit is a named error."""
    from elmcal import core

    try:
        with signals_deferred():
            core.write_file_atomic(os.fspath(path), bytes(data), what)
    except core.Error as e:
        raise InputError(str(e)) from None


def write_text_atomic(path, text: str, what="file"):
    write_bytes_atomic(path, text.encode("utf-8"), what)


_DEFERRED = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)


@contextlib.contextmanager
def signals_deferred():
    """Hold SIGTERM, SIGINT and SIGHUP back while a write runs: a signal that arrives is noted and
    raised again when the write is done, so a kill lands before the write or after it, never in its
    middle. (Outside writes the CLI dies at once on SIGTERM, even inside long computations of the
    core.) Only the main thread may change handlers; elsewhere this does nothing."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got = []
    old = {s: signal.signal(s, lambda signum, _frame: got.append(signum)) for s in _DEFERRED}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        for s in dict.fromkeys(got):  # each once, in the order they came
            signal.raise_signal(s)


@contextlib.contextmanager
def atomic_path(path, what="file"):
    """Yield a scratch path (in a private temporary folder) to write into; when the block succeeds,
    its bytes go to `path` through write_bytes_atomic (so a failed write never leaves a half-written
    file, and devices, FIFOs and symlinks are treated as the core treats them)."""
    path = os.fspath(path)
    with signals_deferred(), tempfile.TemporaryDirectory(prefix="elmcal-") as d:
        tmp = os.path.join(d, os.path.basename(path) or "out")
        try:
            yield tmp
        except OSError as e:  # EFBIG, ENOSPC, ... while the bytes were made: nothing written to `path`
            raise InputError(f"cannot write {what} '{path}': {e.strerror or e} (nothing written; "
                             "the old file, if any, is kept)") from None
        with open(tmp, "rb") as f:
            data = f.read()
        write_bytes_atomic(path, data, what)


_DECIMAL = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?")  # ASCII digits only


def excerpt(text, limit: int = 60) -> str:
    """A bounded, escaped excerpt of bad input for a message (control bytes and long lines shown safely)."""
    t = str(text)
    out = t[:limit].encode("unicode_escape").decode("ascii")
    return out + (f"... ({len(t)} characters)" if len(t) > limit else "")


def _float_or_none(token):
    try:
        return float(token)
    except ValueError:
        return None


def parse_number(token: str, where: str) -> float:
    """A finite float from a plain decimal (sign, digits, point, exponent: no '1_000', 'inf', hex);
    the error names `where` and an excerpt of the token."""
    if not _DECIMAL.fullmatch(token):
        if token.strip().lstrip("+-").lower() in ("nan", "inf", "infinity"):
            raise InputError(f"{where}'{excerpt(token)}' is not finite")
        raise InputError(f"{where}'{excerpt(token)}' is not a number" + (
            " (plain decimals only: digits, a point, an exponent)" if _float_or_none(token) is not None else ""))
    v = float(token)
    if not np.isfinite(v):
        raise InputError(f"{where}'{excerpt(token)}' is not finite")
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


def read_bytes(path, what="file") -> bytes:
    """A file's bytes; \raises InputError naming the file when it cannot be read."""
    try:
        with open(path, "rb") as f:
            return f.read()
    except OSError as e:
        raise InputError(f"cannot open {what} '{path}': {e.strerror}") from None


def is_calibration_file(path) -> bool:
    """True for a calibration file (format elmcal-calibration), false for another file (an
    elmcal-model file): the core's one detector. \raises InputError when the file cannot be read."""
    from elmcal import core

    return core.detect_format(read_bytes(path, "calibration file")) == "elmcal-calibration"
