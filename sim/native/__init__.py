"""The simulator's compiled helpers (built by ``make setup``: ``python -m sim.native.build``).

:func:`load` returns the cffi module, or None (with one warning per process) when it was not
built: the callers then run their pure-Python reference implementation, slower, same results.
"""

from __future__ import annotations

from types import ModuleType

from host.native import load_compiled

# SIM_NATIVE=0 forces the pure-Python paths (the results-identical test and the benches use it)
DISABLE_ENV = "SIM_NATIVE"


def load() -> ModuleType | None:
    """The compiled module (``.ffi``, ``.lib``), or None."""
    return load_compiled("sim.native._sim_native", DISABLE_ENV,
                         "running the pure-Python plant and firmware model, several times slower")
