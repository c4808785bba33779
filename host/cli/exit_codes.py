"""The ``host`` command's exit statuses, one meaning each (documented in the README).

Every subcommand returns one of these from ``run(args)``; scripts and CI branch on them.
"""

from __future__ import annotations

from enum import IntEnum


class ExitCode(IntEnum):
    OK = 0              # completed as asked
    INTERNAL = 1        # a bug or an unforeseen error (traceback with -vv)
    USAGE = 2           # bad usage or input: an option, a file, a key; one line names it
    SAFETY_STOP = 3     # a run ended on a safety stop: arena edge, runaway, link lost for good
    GOALS_MISSED = 4    # a bench ran but missed its goals (it prints goals_met and the misses)


# stop reasons of a run (host/loop.py) that are safety stops; 'link_lost' ends a run whose link
# did not come back within its grace
SAFETY_STOP_REASONS = frozenset({"arena edge", "runaway", "link_lost", "link lost"})


def for_stop_reason(stop_reason: str) -> ExitCode:
    """The exit status of a run that ended with ``stop_reason`` (``completed``, ``interrupted``...)."""
    return ExitCode.SAFETY_STOP if stop_reason in SAFETY_STOP_REASONS else ExitCode.OK
