"""The runtime's compiled helper (built by ``make setup``: ``python -m sim.native.build``).

:func:`load` returns the cffi module, or None (one warning per process) when it was not built:
the run log then formats its rows in Python (the same text). :func:`load_compiled` is the
one loader behind it and behind ``sim.native.load``.
"""

from __future__ import annotations

import functools
import importlib
import logging
import os
from types import ModuleType

log = logging.getLogger(__name__)

DISABLE_ENV = "HOST_NATIVE"  # HOST_NATIVE=0 forces the pure-Python formatter


def load_compiled(module: str, disable_env: str, fallback: str) -> ModuleType | None:
    """The compiled cffi module ``module`` (``.ffi``, ``.lib``), or None.

    None when ``disable_env`` is set to ``0``, or when the module was not built; the latter is
    logged once per process with ``fallback`` (what runs instead).
    """
    if os.environ.get(disable_env, "1") == "0":
        return None
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        _warn_not_built(module, fallback, str(exc))
        return None


@functools.lru_cache(maxsize=None)
def _warn_not_built(module: str, fallback: str, reason: str) -> None:
    log.warning("%s is not built (%s): %s; build it with 'make setup'", module, reason, fallback)


def load() -> ModuleType | None:
    """The compiled run-log formatter, or None."""
    return load_compiled("host.native._host_native", DISABLE_ENV, "formatting rows in Python")
