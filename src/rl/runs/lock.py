"""One ``rl`` process at a time in a run directory.

Two processes that train into the same ``runs/<variant>/seed<k>/`` (a second terminal's
``rl --resume true``, a sweep started twice) would each append evaluation rows and
replace the other's checkpoints: a run that is neither. A training process holds an
exclusive ``flock`` on ``<run_dir>/rl.lock`` from the moment it is known to start until
it ends; the kernel releases the lock when the process dies, however it dies (a SIGKILL
too), so a killed run leaves nothing to clean up and resumes at once. The file keeps who
took the lock last (pid, host, since when), for the message a second process prints and
for ``sweep --status``. It is not a record of the run: nothing reads it but this module.

On NFS, Linux maps ``flock`` to a POSIX lock that the server keeps, so hosts that share
``output_root`` see each other's locks; on a disk of its own, a host guards its own runs.
"""

from __future__ import annotations

import datetime
import errno
import fcntl
import json
import os
import socket
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

RUN_LOCK = "rl.lock"
# A probe (run_directory_holder) takes a shared lock for an instant; a start that meets
# one tries again a few times rather than report a process that is not there.
ATTEMPTS, PAUSE_S = 5, 0.05


def _holder(path: Path) -> str:
    """Who took the lock last, as ``rl.lock`` says (written once it was taken)."""
    try:
        info = json.loads(path.read_text())
        return f"pid {info['pid']} on host {info['host']}, since {info['since']}"
    except (OSError, ValueError, KeyError, TypeError):  # being written, or not ours
        return "which process is not recorded"


def in_use_error(run_dir: Path, holder: str) -> ValueError:
    """The refusal of a second process in ``run_dir``, whose lock ``holder`` holds."""
    return ValueError(
        f"{run_dir} is in use: another rl process trains there ({holder}); wait for it to "
        "end, or stop it (Ctrl-C, or kill) and continue the run with --resume true"
    )


def run_directory_holder(run_dir: Path) -> str | None:
    """Who trains in ``run_dir`` now (pid, host, since), or None: no process holds its
    lock. Creates and writes nothing."""
    path = run_dir / RUN_LOCK
    try:
        fd = os.open(path, os.O_RDONLY)
    except FileNotFoundError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return _holder(path)
    except OSError:  # a filesystem without locks: no process can hold one either
        return None
    finally:
        os.close(fd)  # releases the shared lock, if it was taken
    return None


@contextmanager
def hold_run_directory(run_dir: Path) -> Iterator[None]:
    """Hold ``run_dir``'s lock for the ``with`` block (the directory must exist), or
    raise :func:`in_use_error`'s ``ValueError`` if another process holds it. On a
    filesystem without locks: a note on stderr, and the block runs unguarded."""
    path = run_dir / RUN_LOCK
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        for attempt in range(ATTEMPTS):
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if attempt == ATTEMPTS - 1:
                    raise in_use_error(run_dir, _holder(path)) from None
                time.sleep(PAUSE_S)
            except OSError as error:
                if error.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS):
                    raise
                print(
                    f"note: cannot lock {path} ({error.strerror}): nothing stops a second "
                    "rl process from training into the same directory",
                    file=sys.stderr,
                )
                break
        since = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
        info = {"pid": os.getpid(), "host": socket.gethostname(), "since": since}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(info).encode(), 0)
        yield
    finally:
        os.close(fd)  # releases the lock
