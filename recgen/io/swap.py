"""File-system primitives for output that is never lost: atomic exchange, leftover recovery.

:func:`exchange` swaps two directory entries in one step with Linux'
``renameat2(RENAME_EXCHANGE)`` (glibc 2.28+, called through ctypes), so the
target path always names a complete tree: the old one before the call, the
new one after it. Where the call is missing (another OS, an old libc) or the
file system refuses it (``EINVAL``, ``ENOSYS``, ``ENOTSUP``: some network and
FUSE file systems), it returns False and :func:`recgen.io.atomic.write_tree`
falls back to two renames, old tree aside into ``.<name>.old-<pid>-*/tree``,
then the new one in; only between those two renames is the target missing,
and the next run puts the old tree back (:func:`recover`).

Scratch names carry the writer's process id (``.<name>.tmp-<pid>-*``), so a
later run removes the leftovers of a run that was killed, and only of one
that is no longer alive (a concurrent run's scratch folder is left alone).
"""

from __future__ import annotations

import ctypes
import errno
import os
import re
import shutil
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from recgen.core.errors import InputError

__all__ = [
    "exchange",
    "recover",
    "alive",
    "scratch_prefix",
    "sweep_scratch",
    "scratch_errors",
    "writers",
]

_AT_FDCWD = -100
_RENAME_EXCHANGE = 2
_UNSUPPORTED = {errno.EINVAL, errno.ENOSYS, getattr(errno, "ENOTSUP", errno.EOPNOTSUPP)}


#: renameat2(olddirfd, oldpath, newdirfd, newpath, flags) -> 0 or -1 (errno set)
_Renameat2 = Callable[[int, bytes, int, bytes, int], int]


def _renameat2() -> _Renameat2 | None:
    """libc's renameat2, or None where this libc has none."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        func = libc.renameat2
    except (OSError, AttributeError):
        return None
    func.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    func.restype = ctypes.c_int
    return func


_RENAMEAT2 = _renameat2()


def exchange(a: Path, b: Path) -> bool:
    """Swap the entries ``a`` and ``b`` (both must exist) atomically; False if unsupported.

    Raises OSError for a real failure (permissions, a missing entry).
    """
    if _RENAMEAT2 is None:
        return False
    if _RENAMEAT2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in _UNSUPPORTED:
        return False
    raise OSError(code, os.strerror(code), str(a), None, str(b))


def scratch_prefix(kind: str, name: str = "") -> str:
    """``.<name>.<kind>-<pid>-`` or ``recgen-<kind>-<pid>-``: names a later run can clear."""
    if name:
        return f".{name}.{kind}-{os.getpid()}-"
    return f"recgen-{kind}-{os.getpid()}-"


def alive(pid: int) -> bool:
    """Whether process ``pid`` exists (a scratch folder of a live run is not a leftover)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _leftovers(parent: Path, pattern: re.Pattern[str]) -> list[tuple[Path, str]]:
    """(path, kind) of scratch folders in ``parent`` matching ``pattern`` whose writer is dead."""
    out: list[tuple[Path, str]] = []
    try:
        entries = sorted(parent.iterdir())
    except OSError:
        return out
    for entry in entries:
        match = pattern.fullmatch(entry.name)
        pid = match["pid"] if match else None  # no pid: written by an older recgen
        if match and entry.is_dir() and not entry.is_symlink() and not (pid and alive(int(pid))):
            out.append((entry, match["kind"]))
    return out


def recover(target: Path) -> None:
    """Clear up after a killed :func:`recgen.io.atomic.write_tree` of ``target``.

    A missing target whose old tree was set aside (``.<name>.old-*/tree``)
    gets it back; then every dead run's ``.<name>.tmp-*`` and
    ``.<name>.old-*`` folder is removed (a tmp folder is an unfinished new
    tree, or after an exchange the replaced old one).
    """
    name = re.escape(target.name)
    pattern = re.compile(rf"\.{name}\.(?P<kind>tmp|old)-(?:(?P<pid>\d+)-)?[a-z0-9_]+")
    found = _leftovers(target.parent, pattern)
    if not os.path.lexists(target):
        for path, kind in found:
            if kind == "old" and (path / "tree").is_dir():
                os.rename(path / "tree", target)
                break
    for path, _ in found:
        shutil.rmtree(path, ignore_errors=True)


def writers(parent: Path) -> list[tuple[int, str]]:
    """(pid, tree name) of the live runs writing a tree into ``parent`` (not this one).

    Read from their scratch folders' names (``.<name>.tmp-<pid>-*``), so a
    run waiting for the folder's lock can say whom it waits for.
    """
    pattern = re.compile(r"\.(?P<name>.+)\.(?:tmp|old)-(?P<pid>\d+)-[a-z0-9_]+")
    out = set()
    try:
        entries = list(parent.iterdir())
    except OSError:
        return []
    for entry in entries:
        match = pattern.fullmatch(entry.name)
        if match and int(match["pid"]) != os.getpid() and alive(int(match["pid"])):
            out.add((int(match["pid"]), match["name"]))
    return sorted(out)


def sweep_scratch(root: Path, kind: str) -> None:
    """Remove dead runs' ``recgen-<kind>-<pid>-*`` folders under ``root`` (e.g. $TMPDIR)."""
    pattern = re.compile(rf"recgen-(?P<kind>{re.escape(kind)})-(?P<pid>\d+)-[a-z0-9_]+")
    for path, _ in _leftovers(root, pattern):
        shutil.rmtree(path, ignore_errors=True)


#: The file-system errors a scratch folder can raise that the user fixes (space, rights).
_SCRATCH_ERRNOS = {errno.ENOSPC, errno.EACCES, errno.EPERM, errno.EROFS, errno.EDQUOT}


@contextmanager
def scratch_errors(folder: Path | str, what: str) -> Iterator[None]:
    """Turn a full, read-only or forbidden scratch ``folder`` into an InputError naming it.

    ``what`` says what the folder holds (``"the verification build"``); other errors pass.
    """
    try:
        yield
    except OSError as exc:
        if exc.errno not in _SCRATCH_ERRNOS:
            raise
        raise InputError(
            f"the scratch folder {folder} (for {what}) failed: {os.strerror(exc.errno)}"
            f"{f' ({exc.filename})' if exc.filename else ''}; free space there, or point "
            "TMPDIR at a writable folder with room"
        ) from None
