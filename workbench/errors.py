"""Exceptions whose messages tell the user what went wrong and what to do.

The command line turns every ``WorkbenchError`` into one line on stderr and exit code 2
(:data:`EXIT_BAD_INPUT`); every exit code is defined here, once (:data:`EXIT_CODES`).
"""

from __future__ import annotations


class WorkbenchError(Exception):
    """Base of every error caused by the user's input (file, parameters, placement)."""


class PartError(WorkbenchError):
    """The part file cannot be read or holds no usable surface."""


class ParameterError(WorkbenchError):
    """A parameter is outside the range the method can work with."""


class PlanError(WorkbenchError):
    """A planning stage cannot produce a plan for this part and these parameters."""


#: Exit codes of the ``workbench`` command line: code -> meaning (the README's "Exit codes" table
#: lists exactly these; tests/test_readme.py compares them).
EXIT_OK = 0
EXIT_INTERNAL_ERROR = 1
EXIT_BAD_INPUT = 2
EXIT_INCOMPLETE = 3
EXIT_RAPID_CHECK = 4
EXIT_INTERRUPTED = 130
EXIT_CODES: dict[int, str] = {
    EXIT_OK: "complete: every file written, nothing left out",
    EXIT_INTERNAL_ERROR: "internal error (a bug: the message says how to get the traceback with --debug)",
    EXIT_BAD_INPUT: "bad input: the reason and what to do on stderr, nothing written",
    EXIT_INCOMPLETE: "incomplete (workbench plan): the files are written, but the program leaves out scan "
    "lines or poses, or the coverage is below --coverage-target; the summary says what and what to try",
    EXIT_RAPID_CHECK: "RAPID check failed (workbench plan): our check found problems in the written modules; "
    "do not load them (report it)",
    EXIT_INTERRUPTED: "interrupted (Ctrl+C)",
}
