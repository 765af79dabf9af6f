"""The compiled C++ core, as the rest of the package sees it: the one module that
imports ``elmcal._core`` (the pybind11 extension). Everything else imports these
names from here (or from ``elmcal``), so that the bindings have one face in Python.
The option structs (``CalibrateOptions``, ``CompensatorOptions``, ``ElmOptions``,
``JointErrorOptions``, ``IdentificationOptions``) carry the one set of defaults."""
from __future__ import annotations

from elmcal._core import *  # noqa: F401,F403  (every binding; _core.pyi lists them)
from elmcal._core import __version__  # noqa: F401  the VERSION file, through elmcal::version()
from elmcal._core import comau as comau_native  # noqa: F401  Comau conventions (elmcal.control.comau wraps them)
