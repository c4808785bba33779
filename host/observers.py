"""Observers of the loop (recorder, live view, progress, snapshot): called on the loop's
thread, and never allowed to stop it. None of them is needed for safety, so one that fails
is switched off with one log line, and the run goes on."""

from __future__ import annotations

import logging
from typing import Any, Callable

log = logging.getLogger(__name__)


def notify(observers: list[Callable[..., None]], *args: Any) -> None:
    for observe in list(observers):
        try:
            observe(*args)
        except Exception as exc:  # noqa: BLE001 (an observer must never end a run)
            observers.remove(observe)
            log.error("%s failed and is switched off for the rest of the run: %s",
                      _name(observe), str(exc).splitlines()[0] if str(exc) else type(exc).__name__)


def _name(fn: Callable[..., None]) -> str:
    owner = getattr(fn, "__self__", None)
    return type(owner).__name__ if owner is not None else getattr(fn, "__qualname__", repr(fn))
