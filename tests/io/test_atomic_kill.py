"""write_tree killed between any two file-system calls never loses the output folder.

A kill is simulated, not timed: every file-system primitive write_tree uses
(mkdir, chmod, write, rename, exchange, unlink, rmdir, rmtree) is wrapped, and
at call k it raises a BaseException and refuses every later call, so no
cleanup code can touch the disk afterwards, as after a SIGKILL. For every k
the target must hold the complete old tree or the complete new one (with the
two-rename fallback it may be missing, with the old tree kept aside), and the
next run must end with exactly its own tree and no leftovers beside it.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from recgen.io import swap
from recgen.io.atomic import write_tree

DEAD_PID = 99_999_999  # above Linux' largest pid_max (2^22): no such process


def _tree(version: str) -> dict[str, str]:
    """A recgen generate folder (its manifest lists the files), stamped ``version``."""
    files = {"a.c": f"/* {version} */\n", "sub/b.h": f"#define V {version!r}\n"}
    manifest = {"recgen_version": version, "files": {name: "" for name in files}}
    return {**files, "manifest.json": json.dumps(manifest)}


OLD, NEW, THIRD = _tree("old"), _tree("new"), _tree("third")


def _state(path: Path) -> dict[str, str] | None:
    if not path.is_dir():
        return None
    return {
        p.relative_to(path).as_posix(): p.read_text()
        for p in sorted(path.rglob("*"))
        if p.is_file()
    }


class _Killed(BaseException):
    """The simulated SIGKILL (a BaseException: no ``except Exception`` swallows it)."""


class _Killer:
    """Wraps the file-system primitives; call number ``at`` (0-based) and all later ones die."""

    def __init__(self, monkeypatch, at: int | None) -> None:
        self.at, self.calls, self.dead = at, 0, False
        for module, name in (
            (os, "mkdir"), (os, "chmod"), (os, "rename"), (os, "unlink"), (os, "rmdir"),
            (shutil, "rmtree"), (swap, "exchange"),
        ):  # fmt: skip
            monkeypatch.setattr(module, name, self._wrap(getattr(module, name)))
        write_bytes = Path.write_bytes

        def partial_write(path: Path, data: bytes) -> int:
            self._step(lambda: write_bytes(path, data[: len(data) // 2]))  # dies half-written
            return write_bytes(path, data)

        monkeypatch.setattr(Path, "write_bytes", partial_write)

    def _step(self, on_kill=None) -> None:
        if self.dead:
            raise _Killed
        if self.at is not None and self.calls == self.at:
            if on_kill is not None:
                on_kill()
            self.dead = True
            raise _Killed
        self.calls += 1

    def _wrap(self, func):
        def wrapped(*args, **kwargs):
            self._step()
            return func(*args, **kwargs)

        return wrapped


def _leftovers(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if p.name.startswith(".out."))


@pytest.mark.parametrize("mode", ["exchange", "two-renames"])
def test_kill_at_every_step(mode, tmp_path, monkeypatch):
    if mode == "exchange" and swap._RENAMEAT2 is None:
        pytest.skip("this libc has no renameat2: only the fallback runs here")
    if mode == "exchange":  # the exchange must really be used, not fall back silently
        probe_a, probe_b = tmp_path / "pa", tmp_path / "pb"
        probe_a.mkdir(), probe_b.mkdir()
        (probe_a / "x").write_text("a")
        if not swap.exchange(probe_a, probe_b):
            pytest.skip("this file system refuses RENAME_EXCHANGE: only the fallback runs")
        assert (probe_b / "x").read_text() == "a"
    else:
        monkeypatch.setattr(swap, "exchange", lambda a, b: False)

    def fresh(k: int) -> Path:
        root = tmp_path / f"k{k}"
        root.mkdir()
        write_tree(root / "out", OLD)
        return root / "out"

    first = fresh(-1)
    with monkeypatch.context() as m:  # count the steps of an uninterrupted run
        counter = _Killer(m, None)
        write_tree(first, NEW)
        steps = counter.calls
    assert _state(first) == NEW
    assert steps >= 10  # mkdtemp, chmod, 3 writes (+ mkdir), the swap, the old tree's removal
    for k in range(steps):
        target = fresh(k)
        with monkeypatch.context() as m:
            m.setattr(os, "getpid", lambda: DEAD_PID)  # the killed run's scratch names
            _Killer(m, k)
            with pytest.raises(_Killed):
                write_tree(target, NEW)
        state = _state(target)
        if state is None:  # only between the fallback's two renames
            assert mode == "two-renames", k
            (aside,) = [p for p in target.parent.iterdir() if p.name.startswith(".out.old-")]
            assert _state(aside / "tree") == OLD, k
        else:
            assert state in (OLD, NEW), (k, state)
        write_tree(target, THIRD)  # the next run recovers and writes its own tree
        assert _state(target) == THIRD, k
        assert _leftovers(target.parent) == [], k


def test_recover_puts_the_old_tree_back_and_keeps_live_scratch(tmp_path):
    """Target missing, old tree aside (an older recgen's layout, no pid): it comes back."""
    aside = tmp_path / ".out.old-abc123" / "tree"
    aside.mkdir(parents=True)
    (aside / "f").write_text("old")
    (tmp_path / ".out.tmp-zz9").mkdir()  # an older recgen's unfinished new tree
    live = tmp_path / f".out.tmp-{os.getpid()}-q1"  # a running writer's scratch: kept
    live.mkdir()
    (tmp_path / ".outer.tmp-1-x").mkdir()  # another target's: not ours to touch
    swap.recover(tmp_path / "out")
    assert (tmp_path / "out" / "f").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["out", live.name, ".outer.tmp-1-x"]
    )


def test_killed_scratch_folder_is_swept_by_the_next_run(tmp_path):
    """A real SIGKILL inside a verify scratch folder; the next run removes what it left."""
    code = (
        "import os, signal, tempfile\n"
        "from recgen.io import swap\n"
        "d = tempfile.mkdtemp(prefix=swap.scratch_prefix('verify'))\n"
        "open(os.path.join(d, 'lib.so'), 'w').write('x')\n"
        "os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    env = {**os.environ, "TMPDIR": str(tmp_path)}
    proc = subprocess.run([sys.executable, "-c", code], env=env, timeout=120, check=False)
    assert proc.returncode == -9
    (left,) = list(tmp_path.iterdir())
    assert left.name.startswith("recgen-verify-")
    mine = Path(tempfile.mkdtemp(prefix=swap.scratch_prefix("verify"), dir=tmp_path))
    swap.sweep_scratch(tmp_path, "verify")
    assert list(tmp_path.iterdir()) == [mine]  # the dead run's folder gone, a live one kept
