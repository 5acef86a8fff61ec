"""The project's errors as a user sees them: one ``error: ...`` line and exit status 2.

An error the project raises on purpose (a missing dataset or model, a size that does not
fit, a bad value, a run directory in use) carries a message written for the user, who can
fix what it names: :func:`exit_status` prints it as ``error: <message>`` with a hint for
the traceback, and returns 2. The same error raised inside a library may be a bug there
or here, and keeps its traceback; so does every error while debugging
(``python -m src.cli --debug ...`` or ``DREAMER_DEBUG=1``).

One mapping for every way a command runs: ``python -m src.cli`` wraps each command in
it, and so does ``src.rl.train.main``, which a sweep's Ray trial calls in its own
process with its output in the trial's log: that log ends with the ``error:`` line a
command line would print, and the trial fails with status 2 as the command does.
"""

from __future__ import annotations

import os
import sys
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

DEBUG_ENV = "DREAMER_DEBUG"
USER_ERROR_STATUS = 2
PACKAGE_DIR = Path(__file__).resolve().parents[1]
# The repository's own scripts (scripts/analysis/...), whose errors are the project's too.
SCRIPTS_DIR = PACKAGE_DIR.parent / "scripts"


class ProjectError(Exception):
    """An error for the user to fix that is none of Python's kinds below (a machine
    without a library the project needs: src.kitchen.gl's GLUnavailableError)."""


# What a user can fix: a bad value, a missing, occupied or forbidden path, and the
# project's own.
USER_ERRORS = (ValueError, FileNotFoundError, FileExistsError, PermissionError, ProjectError)


def debugging() -> bool:
    """Whether errors keep their traceback: ``DREAMER_DEBUG`` set to anything but 0."""
    return os.environ.get(DEBUG_ENV, "") not in ("", "0")


@contextmanager
def debug_mode() -> Iterator[None]:
    """:func:`debugging` true within, through the environment, so that a command run in
    this process (a nested :func:`exit_status`) or started from it (a sweep's serial
    trial) keeps its tracebacks too; the variable is put back afterwards."""
    previous = os.environ.get(DEBUG_ENV)
    os.environ[DEBUG_ENV] = "1"
    try:
        yield
    finally:
        if previous is None:
            del os.environ[DEBUG_ENV]
        else:
            os.environ[DEBUG_ENV] = previous


def raised_by_project(error: BaseException) -> bool:
    """Whether ``error`` was raised by a module of this package or one of the
    repository's scripts (the innermost frame)."""
    frames = traceback.extract_tb(error.__traceback__)
    if not frames:
        return False
    where = Path(frames[-1].filename).resolve()
    return where.is_relative_to(PACKAGE_DIR) or where.is_relative_to(SCRIPTS_DIR)


def exit_status(command: Callable[[], int | None]) -> int:
    """``command()``'s exit status (None counts as 0); a user error the project raised is
    printed as ``error: <message>`` on stderr, with the way to its traceback, and gives
    :data:`USER_ERROR_STATUS`. Any other error propagates."""
    try:
        return int(command() or 0)
    except USER_ERRORS as error:
        if debugging() or not raised_by_project(error):
            raise
        print(f"error: {error}", file=sys.stderr)
        print(f"(the traceback: python -m src.cli --debug ... or {DEBUG_ENV}=1)", file=sys.stderr)
        return USER_ERROR_STATUS
