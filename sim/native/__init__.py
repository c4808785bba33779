"""The simulator's compiled helpers (built by ``make setup``: ``python -m sim.native.build``).

:func:`load` returns the cffi module, or None (with one warning per process) when it was not
built: the callers then run their pure-Python reference implementation, slower, same results.
"""

from __future__ import annotations

import logging
import os

log = logging.getLogger(__name__)
_warned = False

# SIM_NATIVE=0 forces the pure-Python paths (the results-identical test and the benches use it)
DISABLE_ENV = "SIM_NATIVE"


def load():
    """The compiled module (``.ffi``, ``.lib``), or None."""
    global _warned
    if os.environ.get(DISABLE_ENV, "1") == "0":
        return None
    try:
        from sim.native import _sim_native  # type: ignore[attr-defined]
    except ImportError as exc:
        if not _warned:
            _warned = True
            log.warning("the compiled simulator (sim/native) is not built (%s): running the pure-Python "
                        "plant and firmware model, several times slower; build it with 'make setup'", exc)
        return None
    return _sim_native
