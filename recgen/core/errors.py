"""Error types that map to the CLI's exit statuses.

Every command exits 0 when done, 1 when the design cannot be realised or fails
its own checks (:class:`DesignError`), and 2 for bad input (:class:`InputError`).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from recgen.core.advice import Fix

__all__ = ["RecgenError", "InputError", "DesignError", "EXIT_OK", "EXIT_DESIGN", "EXIT_INPUT"]

EXIT_OK = 0
EXIT_DESIGN = 1
EXIT_INPUT = 2


class RecgenError(Exception):
    """Base class: a message for the user, never a traceback."""

    exit_code = EXIT_DESIGN


class InputError(RecgenError):
    """Bad input: a config field, a name or a path. Exit status 2."""

    exit_code = EXIT_INPUT


class DesignError(RecgenError):
    """The design cannot be realised or fails its own checks. Exit status 1.

    ``fixes``: drive-file changes that may cure it (:class:`recgen.core.advice.Fix`),
    as data beside the sentence; :func:`recgen.stages.advise.advise_error` keeps the
    ones with which the design can be made.
    """

    exit_code = EXIT_DESIGN

    def __init__(self, message: str = "", *, fixes: Iterable[Fix] = ()) -> None:
        super().__init__(message)
        self.fixes = tuple(fixes)


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP arrived: unwound like Ctrl-C, so atomic writes roll back."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum
