"""SIGTERM/SIGHUP during a write roll it back; writers of one folder take turns.

The signal is sent by the process to itself from inside write_tree (a
wrapped ``swap.recover``), so it arrives at a known point, not after a sleep.
"""

from __future__ import annotations

import json
import os
import signal
import threading
from pathlib import Path

import pytest

from recgen.cli import main
from recgen.core.errors import Terminated
from recgen.io import atomic, swap

MANIFEST = json.dumps({"recgen_version": "0", "files": {"a.c": ""}})  # a recgen folder
FILES = {"a.c": "/* new */\n", "manifest.json": MANIFEST}


def _beside(target: Path) -> list[str]:
    """Everything in the target's parent other than the target (leftovers)."""
    return sorted(p.name for p in target.parent.iterdir() if p != target)


def test_sigterm_during_generate_rolls_back(tmp_path, monkeypatch, capsys):
    sig = signal.SIGTERM
    out = tmp_path / "out" / "f32"
    real_recover = swap.recover

    def recover_then_signal(target):
        real_recover(target)
        os.kill(os.getpid(), sig)  # the handler runs at the next bytecode, inside the try

    monkeypatch.setattr(atomic.swap, "recover", recover_then_signal)
    before = signal.getsignal(sig)
    status = main(["generate", "--variant", "f32", "-o", str(out)])
    assert status == 128 + sig
    assert f"terminated by signal {int(sig)}" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()  # the parent it made is gone too
    assert signal.getsignal(sig) is before  # main put the default handler back


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_signal_keeps_the_old_tree(tmp_path, monkeypatch, sig):
    target = tmp_path / "gen"
    atomic.write_tree(target, {**FILES, "a.c": "/* old */\n"})
    real_recover = swap.recover

    def recover_then_signal(t):
        real_recover(t)
        os.kill(os.getpid(), sig)

    def handler(signum, frame):
        raise Terminated(signum)

    monkeypatch.setattr(atomic.swap, "recover", recover_then_signal)
    old_handler = signal.signal(sig, handler)
    try:
        with pytest.raises(Terminated):
            atomic.write_tree(target, FILES)
    finally:
        signal.signal(sig, old_handler)
    assert (target / "a.c").read_text() == "/* old */\n"
    assert _beside(target) == []


def test_second_writer_waits_for_the_first(tmp_path):
    target = tmp_path / "gen"
    done = threading.Event()

    def second_writer():
        atomic.write_tree(target, FILES)
        done.set()

    with atomic._parent_locked(tmp_path):  # the first writer, mid-swap
        thread = threading.Thread(target=second_writer)
        thread.start()
        assert not done.wait(0.5)  # blocked on the lock: nothing written yet
        assert not target.exists()
    thread.join(timeout=30)
    assert done.is_set() and (target / "a.c").read_text() == FILES["a.c"]
    assert _beside(target) == []
