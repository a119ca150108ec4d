"""Write a whole output directory atomically: all files appear, or none do.

The files are written into a temporary directory beside the target (same
file system, so the final ``rename`` is atomic), then swapped in. An existing
target is moved aside first and removed only after the new one is in place;
on any failure the old directory is put back and the temporary one removed,
so a failed generation never leaves partial output.

The swap is one atomic exchange of the two folders (Linux
``renameat2(RENAME_EXCHANGE)``, :mod:`recgen.io.swap`), so at every instant the
target holds the complete old tree or the complete new one. Where the OS or
the file system has no exchange, it falls back to two renames (old tree
aside, new one in): between them the target is missing, and the next run
puts the old tree back. Writers of folders in one parent take turns
(``flock`` on the parent), and SIGTERM/SIGHUP unwind like Ctrl-C
(:func:`recgen.cli.main`), so the rollback runs for them too. Every run
first recovers or removes the leftovers of a killed one
(``.<name>.tmp-<pid>-*``, ``.<name>.old-<pid>-*``).

To avoid destroying user data, an existing target is replaced only if it
is empty or was written by recgen: it, or each of its sub-folders, is a
``recgen generate`` folder (it holds a recgen ``manifest.json``: with
``recgen_version`` and ``files``; another program's ``manifest.json`` does
not count), or it is a ``recgen build`` folder: its
``build.json`` lists every file the folder holds (a file recgen did not
write there, e.g. a CMake build tree, makes it foreign), or the same for a
``recgen fmu`` folder and its ``fmu.json``.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import signal
import sys
import tempfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import ExitStack, contextmanager
from pathlib import Path

from recgen.core.errors import InputError
from recgen.core.names import MANIFEST
from recgen.io import swap

__all__ = [
    "write_tree",
    "write_file",
    "check_target",
    "check_file_target",
    "path_errors",
    "is_recgen_output",
    "build_folder_problem",
    "generate_folder_problem",
    "BUILD_MARKER",
    "FMU_MARKER",
]

#: A ``recgen build`` output folder's own record: lists (with sha256) every file it wrote.
BUILD_MARKER = "build.json"
#: A ``recgen fmu`` output folder's record: lists (with sha256) every FMU it wrote.
FMU_MARKER = "fmu.json"


def build_folder_problem(path: Path, marker: str = BUILD_MARKER) -> str | None:
    """Why ``path`` is not a ``recgen build`` folder (None when it is one, safe to replace).

    It is one when ``build.json`` is a recgen build record and every file
    under ``path`` is ``build.json`` itself or listed in the record's ``files``.
    ``marker=FMU_MARKER``: the same for a ``recgen fmu`` folder and its ``fmu.json``.
    """
    command = "recgen fmu" if marker == FMU_MARKER else "recgen build"
    try:
        record = json.loads((path / marker).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return f"no readable {marker}"
    if not isinstance(record, dict) or record.get("command") != command:
        return f"{marker} is not a {command} record"
    listed = record.get("files")
    if not isinstance(listed, dict):
        return f"{marker} lists no files"
    for p in sorted(path.rglob("*")):
        if p.is_dir() and not p.is_symlink():
            continue
        rel = p.relative_to(path).as_posix()
        if rel != marker and rel not in listed:
            return f"it holds {rel}, which recgen did not write"
    return None


def generate_folder_problem(path: Path) -> str | None:
    """Why ``path`` is not a ``recgen generate`` variant folder (None when it is one).

    It is one when its ``manifest.json`` is a recgen manifest (a JSON object
    with ``recgen_version`` and ``files``) and every file in it is the
    manifest or listed in it: the same rule as for a build folder, so a file
    the user added (notes, a CMake build tree) is never deleted. A folder that
    merely holds some other program's ``manifest.json`` is the user's too.
    """
    try:
        record = json.loads((path / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return f"its {MANIFEST} is not readable JSON"
    if not isinstance(record, dict) or "recgen_version" not in record:
        return f"its {MANIFEST} is not a recgen manifest"
    listed = record.get("files")
    if not isinstance(listed, dict):
        return f"its {MANIFEST} lists no files"
    for p in sorted(path.rglob("*")):
        if p.is_dir() and not p.is_symlink():
            continue
        rel = p.relative_to(path).as_posix()
        if rel != MANIFEST and rel not in listed:
            return f"it holds {rel}, which recgen did not write"
    return None


def _output_problem(path: Path) -> str | None:
    """Why ``path`` may not be replaced (None: empty, or written by recgen)."""
    entries = list(path.iterdir())
    if not entries:
        return None
    if (path / BUILD_MARKER).is_file():
        return build_folder_problem(path)
    if (path / FMU_MARKER).is_file():
        return build_folder_problem(path, FMU_MARKER)
    if (path / MANIFEST).is_file():
        return generate_folder_problem(path)
    subdirs = [e for e in entries if e.is_dir() and not e.is_symlink()]
    if not subdirs or len(subdirs) != len(entries):
        return f"no {MANIFEST} or {BUILD_MARKER}"
    for d in subdirs:
        if not (d / MANIFEST).is_file():
            return f"{d.name}/ holds no {MANIFEST}"
        why = generate_folder_problem(d)
        if why is not None:
            return f"{d.name}/: {why}"
    return None


def is_recgen_output(path: Path) -> bool:
    """True when ``path`` is empty or was written by recgen (safe to replace)."""
    return _output_problem(path) is None


@contextmanager
def path_errors(path: object, fix: str) -> Iterator[None]:
    """Turn an OSError while probing ``path`` (name too long, a loop of links...) into InputError.

    ``fix`` says what to give instead, e.g. "choose another -o DIR".
    """
    try:
        yield
    except OSError as exc:
        raise InputError(f"{path}: cannot use this path ({exc.strerror or exc}): {fix}") from None


def _nearest_existing(path: Path) -> Path:
    """``path`` itself or its closest ancestor that exists."""
    for p in (path, *path.parents):
        if p.exists():
            return p
    return Path(path.anchor)


def _check_location(target: Path, what: str, flag: str) -> None:
    """Refuse, before any work, an output path that cannot be made or that holds the shell.

    A folder on the way that is a file, a folder on the way that is not
    writable, and a target that is (or contains) the current directory:
    replacing it would leave the user's shell in a deleted folder.
    """
    try:
        cwd = Path.cwd()
    except OSError:
        cwd = None
    if cwd is not None and (target == cwd or target in cwd.parents):
        raise InputError(
            f"{what} {target} is the current directory or holds it, and recgen replaces "
            f"the whole of it: give a new sub-folder as {flag}, e.g. out/lab"
        )
    parent = _nearest_existing(target.parent)
    if not parent.is_dir():
        raise InputError(
            f"cannot write {what} {target}: {parent} is a file, not a folder: choose another {flag}"
        )
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(
            f"{what} {target} is not writable (folder {parent} is read-only for you): "
            f"choose a writable {flag}"
        )


def check_target(target: str | os.PathLike[str]) -> Path:
    """The absolute target, or InputError when :func:`write_tree` would refuse to replace it.

    Commands call this before any work, so a bad ``-o DIR`` fails at once.
    """
    if not os.fspath(target):
        raise InputError("-o DIR is empty: give an output folder, e.g. -o out/lab")
    with path_errors(target, "choose another -o DIR"):
        return _check_target(Path(os.path.abspath(target)))


def _check_target(target: Path) -> Path:
    """:func:`check_target` on an absolute path (OSErrors left to the caller)."""
    _check_location(target, "output directory", "-o DIR")
    if target.exists() and not target.is_dir():
        raise InputError(
            f"output directory {target} exists and is a file: choose another -o DIR or remove it"
        )
    why = _output_problem(target) if target.is_dir() else None
    if why is not None:
        raise InputError(
            f"output directory {target} exists and was not written by recgen ({why}): "
            "choose another -o DIR, or move your own files out of it"
        )
    return target


def check_file_target(
    target: str | os.PathLike[str], owned: Callable[[Path], bool], flag: str = "-o"
) -> Path:
    """The absolute path of an output file, or InputError when :func:`write_file` would refuse.

    The folder must exist and be writable; an existing file is replaced only
    when ``owned(path)`` says recgen wrote it (a user's file is never clobbered).
    """
    if not os.fspath(target):
        raise InputError(f"{flag} is empty: give a file name such as design.json")
    with path_errors(target, f"choose another {flag} file"):
        return _check_file_target(target, Path(os.path.abspath(target)), owned, flag)


def _check_file_target(
    target: str | os.PathLike[str], path: Path, owned: Callable[[Path], bool], flag: str
) -> Path:
    """:func:`check_file_target` on an absolute path (OSErrors left to the caller)."""
    if path.is_dir():
        raise InputError(f"{flag} {target}: is a directory; give a file name such as design.json")
    parent = path.parent
    if not parent.exists() or not parent.is_dir():
        near = _nearest_existing(parent)
        why = f"{near} is a file, not a folder" if not near.is_dir() else "it does not exist"
        raise InputError(
            f"{flag} {target}: folder {parent} cannot hold it ({why}): "
            "create the folder or choose another file"
        )
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{flag} {target}: folder {parent} is not writable; choose another file")
    if path.exists() and not owned(path):
        raise InputError(
            f"{flag} {target}: the file exists and was not written by recgen: "
            "choose another file name, or move it away first"
        )
    return path


def write_file(
    target: str | os.PathLike[str],
    text: str,
    owned: Callable[[Path], bool],
    flag: str = "-o",
) -> Path:
    """Write ``text`` (UTF-8) to ``target`` via a temporary file beside it and a rename.

    The checks are :func:`check_file_target`'s; on any failure (or an
    interrupt) the temporary file is removed and an earlier file is untouched.
    """
    path = check_file_target(target, owned, flag)
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
        tmp = None
    except PermissionError as exc:
        raise InputError(
            f"{flag} {target}: not writable ({exc.strerror}); choose another file"
        ) from None
    except OSError as exc:
        raise InputError(
            f"{flag} {target}: cannot write ({exc.strerror}); choose another file"
        ) from None
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
    return path


def _umask() -> int:
    """Current umask (read by setting and restoring it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _check_relative(name: str) -> Path:
    """Refuse absolute paths or ``..`` in a file name of the tree."""
    rel = Path(name)
    if rel.is_absolute() or ".." in rel.parts or not rel.parts:
        raise ValueError(f"file name {name!r} must be relative, without '..'")
    return rel


def write_tree(
    target: str | os.PathLike[str],
    files: Mapping[str, str | bytes | os.PathLike[str]],
    *,
    check: Callable[[Path], None] | None = None,
) -> Path:
    """Atomically replace directory ``target`` with exactly ``files``.

    Parameters
    ----------
    target
        The output directory; parents are created (and removed again on failure).
    files
        ``{relative path: text or bytes}``; text is written as UTF-8 with ``\\n``; a path
        is a finished file (e.g. a streamed trace) moved into the tree.
    check
        Optional callback run on the complete temporary directory before the
        swap; an exception from it aborts the write and leaves no output.

    Returns
    -------
    Path
        The absolute target path.

    Raises
    ------
    InputError
        The target is not writable, is a file, or is a non-recgen directory.
    """
    target = check_target(target)
    rels = {name: _check_relative(name) for name in files}

    created: list[Path] = []  # parents we made, removed again on failure
    parent = target.parent
    missing = [p for p in [parent, *parent.parents] if not p.exists()]
    tmp: Path | None = None
    old: Path | None = None
    swapped = False  # after the exchange, tmp holds the old tree
    stack = ExitStack()
    hold = ExitStack()  # SIGINT/SIGTERM/SIGHUP deferred from the swap to the end
    try:
        for p in reversed(missing):
            p.mkdir()
            created.append(p)
        stack.enter_context(_parent_locked(parent))  # one writer per folder at a time
        swap.recover(target)  # a killed run's old tree back in place, its scratch removed
        tmp = Path(tempfile.mkdtemp(prefix=swap.scratch_prefix("tmp", target.name), dir=parent))
        os.chmod(tmp, 0o777 & ~_umask())
        _write_files(tmp, files, rels)
        if check is not None:
            check(tmp)
        hold.enter_context(_signals_held())  # the swap and the old tree's removal run whole
        if not target.exists():
            os.rename(tmp, target)
            tmp = None
        elif swap.exchange(tmp, target):
            swapped = True
        else:  # no atomic exchange here: two renames (see the module docstring)
            old = Path(tempfile.mkdtemp(prefix=swap.scratch_prefix("old", target.name), dir=parent))
            os.rename(target, old / "tree")
            os.rename(tmp, target)
            tmp = None
        for leftover in (tmp if swapped else None, old):  # signals held: it runs to the end
            if leftover is not None:
                shutil.rmtree(leftover, ignore_errors=True)
        tmp = old = None
    except OSError as exc:
        _rollback(target, tmp, old, created)
        raise _write_error(target, exc) from None
    except BaseException:
        _rollback(target, tmp, old, created)
        raise
    finally:
        stack.close()
        hold.close()  # a deferred signal ends the run here: the new tree whole, no scratch
    return target


def _write_files(
    tmp: Path, files: Mapping[str, str | bytes | os.PathLike[str]], rels: Mapping[str, Path]
) -> None:
    """Write every file into the scratch tree (sorted: the same order on every run)."""
    for name in sorted(files):
        path = tmp / rels[name]
        path.parent.mkdir(parents=True, exist_ok=True)
        data = files[name]
        if isinstance(data, os.PathLike):  # a finished file: moved (copied across devices)
            shutil.move(os.fspath(data), path)
            os.chmod(path, 0o666 & ~_umask())
            continue
        if isinstance(data, str):
            data = data.encode("utf-8")
        path.write_bytes(data)


def _write_error(target: Path, exc: OSError) -> InputError:
    """The user's error for a write the file system refused (permission, full disk...)."""
    if isinstance(exc, PermissionError):
        return InputError(
            f"output directory {target} is not writable ({exc.strerror}): choose a writable -o DIR"
        )
    return InputError(
        f"cannot write output directory {target} ({exc.strerror or exc}): choose a writable -o DIR"
    )


@contextmanager
def _signals_held() -> Iterator[None]:
    """Defer SIGINT, SIGTERM and SIGHUP (blocked, not lost) while the block runs.

    Around the swap and the removal of the old tree: a signal there used to cut the
    removal short and leave ``.<name>.tmp-<pid>-*`` behind; now it is delivered when the
    block ends, and the run exits with the new tree whole and its scratch gone.
    """
    sigs = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}
    try:
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    except (AttributeError, OSError, ValueError):  # no POSIX signal masks here
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


@contextmanager
def _parent_locked(parent: Path) -> Iterator[None]:
    """Hold an exclusive ``flock`` on ``parent`` while a tree is swapped in beside it.

    Two runs writing the same ``-o`` folder at once then take turns (the later
    one's tree wins, whole), the waiting one saying on stderr which pid holds
    the folder (from the holder's scratch folder name); the lock is on the
    directory itself, so no lock file is left behind, and the kernel drops it
    when a killed run's fd closes.
    """
    fd = os.open(parent, os.O_RDONLY | os.O_DIRECTORY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:  # another run holds it: say whom we wait for, then wait
            held = swap.writers(parent)
            who = ", ".join(f"pid {pid} (writing {parent / name})" for pid, name in held)
            print(
                f"recgen: waiting for {who or 'another run writing ' + str(parent)} "
                "to finish: one writer per folder at a time",
                file=sys.stderr,
                flush=True,
            )
            fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def _rollback(target: Path, tmp: Path | None, old: Path | None, created: list[Path]) -> None:
    """Undo a failed :func:`write_tree`: restore the old tree, remove what we made."""
    if tmp is not None:
        shutil.rmtree(tmp, ignore_errors=True)
    if old is not None:
        if not target.exists() and (old / "tree").exists():
            os.rename(old / "tree", target)
        shutil.rmtree(old, ignore_errors=True)
    for p in reversed(created):
        try:
            p.rmdir()
        except OSError:
            pass
