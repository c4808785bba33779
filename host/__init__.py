"""Host runtime: vision, estimation, control, link, loop, logging and the CLI.

The runtime never imports :mod:`sim` or :mod:`calibration`; only :mod:`host.cli`
composes them (the bench and the simulator plug in behind :mod:`host.interfaces`).
"""

__version__ = "0.1.0"
