"""Atomic writes: a reader never sees a half-written cache, preview, checkpoint or directory."""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_output_file(
    path: str | os.PathLike, option: str | None = None, overwrite: bool = True
) -> Path:
    """``path``, or ``ValueError`` naming ``option`` (the command line's name for it)
    when no file can be written there: a directory stands at ``path``, or a file where
    one of its folders should be. With ``overwrite`` False an existing file is refused
    too. Commands call it before their work, so a bad path costs nothing."""
    path = Path(path)
    what = f"{option} {path}" if option else f"cannot write {path}"
    if path.is_dir():
        raise ValueError(f"{what}: that is a directory; name a file (such as {path / 'name'})")
    _check_folders(path.parents, what)
    if not overwrite and path.exists():
        raise ValueError(f"{what} exists; pass --overwrite to replace it, or name another path")
    return path


def check_output_dir(
    path: str | os.PathLike, option: str | None = None, writable: bool = True
) -> Path:
    """``path``, or ``ValueError`` naming ``option`` when no folder can be made there:
    a file stands at ``path`` or where one of the folders above it should be. With
    ``writable`` False a folder this process may not write in passes: a cache that may
    only be read from (its writer checks again, on a miss, before the build)."""
    path = Path(path)
    what = f"{option} {path}" if option else f"cannot write {path}"
    _check_folders([path, *path.parents], what, writable)
    return path


def _check_folders(folders: Iterable[Path], what: str, writable: bool = True) -> None:
    """``ValueError`` when the first of ``folders`` (innermost first) that exists is a
    file, or (``writable``) a folder this process may not write in (a read-only mount,
    another user's)."""
    for folder in folders:
        if folder.exists():
            if not folder.is_dir():
                raise ValueError(f"{what}: {folder} is a file, not a folder; choose another path")
            if writable and not os.access(folder, os.W_OK | os.X_OK):
                raise ValueError(
                    f"{what}: the folder {folder} is not writable; choose another path"
                )
            return


def missing_file(path: str | os.PathLike, what: str) -> str:
    """The message for ``what`` (a subgoal model, a frame encoder) not found at ``path``;
    a folder there is named as one, and so is an empty option (the current folder ``.``)."""
    path = Path(path)
    if path.is_dir():
        empty = " (an empty path is the current folder)" if str(path) == "." else ""
        return f"no {what} at {path}: that is a folder{empty}; name the file itself"
    return f"no {what} at {path}"


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    The temporary file lives in the same directory, so the final ``os.replace`` is a
    rename on one filesystem (atomic on POSIX). On any exception the temporary file is
    removed and whatever was at ``path`` before is left untouched.
    """
    path = check_output_file(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{path.name}.", suffix=suffix if suffix is not None else ".tmp", dir=path.parent
    )
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp makes the file private (0600); give it the mode a plain open() would.
        os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


@contextlib.contextmanager
def atomic_paths(paths: list[Path]) -> Iterator[list[Path]]:
    """:func:`atomic_path` for files that belong together (weights and the config beside
    them): a temporary path for each, and only once every one is written are they renamed
    onto ``paths``. A failure while writing leaves every earlier file as it was, never new
    weights beside an old config. Every path is checked before anything is written."""
    for path in paths:
        check_output_file(path)
    with contextlib.ExitStack() as stack:
        # Each temporary keeps its file's suffix: writers that go by it (safetensors,
        # numpy, SB3's zip) write the format the final name says.
        yield [stack.enter_context(atomic_path(path, suffix=Path(path).suffix)) for path in paths]


def replace_directory(new: Path, final: Path) -> None:
    """Put the finished directory ``new`` at ``final`` (same filesystem): the old one is
    moved aside first and removed once the new one is in place, or moved back if that
    fails, so ``final`` is never half old and half new."""
    old = None
    if final.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".old", dir=final.parent))
        os.replace(final, old / final.name)
    try:
        os.replace(new, final)
    except BaseException:
        if old is not None:
            os.replace(old / final.name, final)
        raise
    finally:
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def file_sha256(path: str | os.PathLike) -> str | None:
    """The SHA-256 of a file's bytes, read a MiB at a time; None when there is no file.
    What the project records of every model file it pins (fingerprints, exported
    policies' headers, benchmarks' JSON lines)."""
    path = Path(path)
    if not path.is_file():
        return None
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
