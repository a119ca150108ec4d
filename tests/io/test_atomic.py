"""Atomic directory replacement: all files or none, old output kept on failure."""

from __future__ import annotations

import json
import os

import pytest

from recgen.core.errors import InputError
from recgen.io.atomic import write_tree


def _manifest(tag: str, files: tuple[str, ...] = ()) -> str:
    """A recgen manifest (what makes a folder replaceable), told apart by ``tag``.

    ``files`` are the other files it lists (a folder holding an unlisted file is
    the user's and is refused).
    """
    listed = {name: "0" * 64 for name in files}
    return json.dumps({"recgen_version": "0.1.0", "files": listed, "tag": tag})


def _listing(path):
    return sorted(str(p.relative_to(path)) for p in path.rglob("*"))


def test_writes_new_tree_with_parents(tmp_path):
    """Missing parents are created and every file has exactly the given bytes."""
    target = tmp_path / "out" / "lab"
    write_tree(target, {"manifest.json": "{}\n", "a/x.c": b"int x;\n"})
    assert (target / "a" / "x.c").read_bytes() == b"int x;\n"
    assert _listing(target) == ["a", "a/x.c", "manifest.json"]
    assert not [p for p in (tmp_path / "out").iterdir() if p.name.startswith(".")]


def test_replaces_existing_output_entirely(tmp_path):
    """A second write replaces the tree: stale files from the first run disappear."""
    target = tmp_path / "lab"
    write_tree(target, {"manifest.json": _manifest("1", ("old.c",)), "old.c": "x"})
    write_tree(target, {"manifest.json": _manifest("2")})
    assert _listing(target) == ["manifest.json"]
    assert (target / "manifest.json").read_text() == _manifest("2")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lab"]


def test_failed_check_leaves_old_tree_and_no_debris(tmp_path):
    """An exception before the swap keeps the previous output byte for byte."""
    target = tmp_path / "lab"
    write_tree(target, {"manifest.json": _manifest("old")})

    def boom(_):
        raise RuntimeError("render failed")

    with pytest.raises(RuntimeError):
        write_tree(target, {"manifest.json": _manifest("new")}, check=boom)
    assert (target / "manifest.json").read_text() == _manifest("old")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lab"]


def test_failure_removes_created_parents(tmp_path):
    """A failed first write leaves not even the parent folders it made."""

    def boom(_):
        raise RuntimeError("x")

    with pytest.raises(RuntimeError):
        write_tree(tmp_path / "a" / "b" / "lab", {"manifest.json": "{}"}, check=boom)
    assert list(tmp_path.iterdir()) == []


def test_refuses_foreign_directory(tmp_path):
    """A directory without manifest.json is user data: InputError, untouched."""
    (tmp_path / "home").mkdir()
    (tmp_path / "home" / "thesis.txt").write_text("keep")
    with pytest.raises(InputError, match="not written by recgen"):
        write_tree(tmp_path / "home", {"manifest.json": "{}"})
    assert (tmp_path / "home" / "thesis.txt").read_text() == "keep"


def test_unwritable_target_is_input_error(tmp_path):
    """A parent that is a file (or a read-only folder) gives InputError naming the path."""
    (tmp_path / "file").write_text("")
    with pytest.raises(InputError, match="-o DIR") as info:
        write_tree(tmp_path / "file" / "lab", {"manifest.json": "{}"})
    assert str(tmp_path / "file" / "lab") in str(info.value)
    if os.geteuid() != 0:  # root ignores permission bits
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        try:
            with pytest.raises(InputError, match="not writable"):
                write_tree(ro / "lab", {"manifest.json": "{}"})
            assert list(ro.iterdir()) == []
        finally:
            ro.chmod(0o700)


def test_rejects_escaping_names(tmp_path):
    """File names are relative and stay inside the tree."""
    with pytest.raises(ValueError):
        write_tree(tmp_path / "lab", {"../x": "1"})
    assert list(tmp_path.iterdir()) == []


def test_a_second_writer_waits_naming_the_holders_pid(tmp_path, capsys, monkeypatch):
    """A run that finds the folder locked says which pid holds it, waits, then writes whole."""
    import subprocess
    import sys
    import textwrap
    import threading

    from recgen.io import swap

    target = tmp_path / "out" / "lab"
    target.parent.mkdir()
    # the holder: another process that locks the folder beside its scratch tree, as
    # write_tree does, and lets go when told to (after the waiting run has asked who)
    holder = textwrap.dedent(
        f"""
        import fcntl, os, sys
        parent = {str(target.parent)!r}
        os.mkdir(os.path.join(parent, f".lab.tmp-{{os.getpid()}}-abc123"))
        fd = os.open(parent, os.O_RDONLY | os.O_DIRECTORY)
        fcntl.flock(fd, fcntl.LOCK_EX)
        print("locked", flush=True)
        sys.stdin.readline()
        """
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", holder], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    asked = threading.Event()
    writers = swap.writers

    def asking(parent):
        found = writers(parent)
        asked.set()
        return found

    monkeypatch.setattr(swap, "writers", asking)

    def release():
        asked.wait(timeout=60)
        proc.stdin.write("\n")
        proc.stdin.flush()

    try:
        assert proc.stdout.readline() == "locked\n"
        threading.Thread(target=release, daemon=True).start()
        write_tree(target, {"manifest.json": _manifest("new", ("a.txt",)), "a.txt": "x"})
    finally:
        proc.wait(timeout=60)
    assert asked.is_set()
    err = capsys.readouterr().err
    assert f"recgen: waiting for pid {proc.pid} (writing {target.parent / 'lab'})" in err
    assert (target / "a.txt").read_text() == "x"
    write_tree(target, {"manifest.json": _manifest("again")})  # the holder is gone now:
    assert sorted(p.name for p in target.parent.iterdir()) == ["lab"]  # its scratch swept
