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
