"""A fuzz corpus for the command line (issue 26, item 2): every command, its own options with
hostile values, and input paths that do not exist.

Whatever the options, each run must end as a user mistake: exit 2, one message on stderr
that names what is wrong (the option, or the missing file), no traceback, and nothing
written in the folder it ran in. The options and their kinds are read from recgen's own
argument parser, so a new option is fuzzed without editing this file.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from recgen.cli import _build_parser, main

#: Values a hurried or hostile user types for an option.
HOSTILE = (
    "",
    "-1",
    "0",
    "nan",
    "inf",
    "-inf",
    "1e400",
    "1e-400",
    "99999999999999999999999",
    "abc",
    "1 ms",
    "10 parsecs",
    "--",
    "-",
    "ü",
    "\x00",
    "../../etc/passwd",
    "/dev/null",
    "tcp://",
    "q7",
    "all,q7",
    "cortex-z9",
    " ",
    "1,2,3",
)

MISSING = "no such drive/missing.toml"


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = _build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sub.choices)


COMMANDS = _subparsers()
#: the commands that read an input path (the fuzzed runs give one that does not exist)
READERS = sorted(
    name for name, p in COMMANDS.items() if any(not a.option_strings for a in p._actions)
)


def _options(command: str) -> list[argparse.Action]:
    return [
        a
        for a in COMMANDS[command]._actions
        if a.option_strings and not isinstance(a, (argparse._HelpAction, argparse._VersionAction))
    ]


def _positionals(command: str) -> list[str]:
    """A missing path for each positional (at least one, so no command reads a bundled file)."""
    out = []
    for a in COMMANDS[command]._actions:
        if not a.option_strings:
            out.append(MISSING)
    return out


@st.composite
def command_lines(draw) -> list[str]:
    command = draw(st.sampled_from(READERS))
    argv = [command, *_positionals(command)]
    options = _options(command)
    for action in draw(st.lists(st.sampled_from(options), max_size=4, unique_by=id)):
        argv.append(draw(st.sampled_from(action.option_strings)))
        if action.nargs == 0:
            continue
        if action.choices and draw(st.booleans()):
            argv.append(str(draw(st.sampled_from(sorted(map(str, action.choices))))))
        else:
            argv.append(draw(st.sampled_from(HOSTILE)))
    return argv


def _run(argv: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse: a malformed option
            rc = exc.code if isinstance(exc.code, int) else 2
    return rc, err.getvalue()


def _names_it(command: str, message: str) -> bool:
    """The message names the missing path or an option (the one given, or one required)."""
    named = ["missing.toml", *(o for a in _options(command) for o in a.option_strings)]
    return any(n in message for n in named)


def _listing(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def test_every_reading_command_is_fuzzed():
    """The corpus reaches every command that takes an input path."""
    assert set(READERS) >= {"design", "generate", "build", "simulate", "identify", "verify"}


@settings(
    max_examples=300,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(argv=command_lines())
def test_fuzzed_command_lines_end_in_exit_2_naming_the_option_or_the_file(
    argv, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    before = _listing(tmp_path)
    rc, err = _run(argv)
    assert rc == 2, (argv, rc, err)
    assert "Traceback" not in err
    message = err.strip().splitlines()[-1]
    assert message.startswith(("recgen: error:", f"recgen {argv[0]}: error:")), (argv, err)
    assert _names_it(argv[0], message), (argv, message)
    assert _listing(tmp_path) == before, argv  # nothing written, not even a scratch folder
    assert not os.path.exists(tmp_path / "out")


@pytest.mark.parametrize("command", READERS)
def test_each_command_with_a_missing_input_names_it(command, tmp_path, monkeypatch):
    """The plain case of the corpus, per command: the missing path in the sentence, exit 2."""
    monkeypatch.chdir(tmp_path)
    rc, err = _run([command, *_positionals(command)])
    assert rc == 2 and "Traceback" not in err
    assert _names_it(command, err.strip().splitlines()[-1]), err
    assert _listing(tmp_path) == []


def test_a_nul_byte_in_a_path_or_value_is_exit_2_naming_it(tmp_path, monkeypatch):
    """No OS path holds a NUL byte (Python raises ValueError): a sentence, not a traceback."""
    monkeypatch.chdir(tmp_path)
    rc, err = _run(["design", "lab\x00.toml"])
    assert rc == 2 and "Traceback" not in err
    assert "argument 'lab\\x00.toml' holds a NUL byte" in err
    rc, err = _run(["identify", MISSING, "--closed-loop=\x00"])
    assert rc == 2 and "--closed-loop '\\x00' holds a NUL byte" in err
    rc, err = _run(["verify", "--json", "out\x00"])  # a flag without a value is not named
    assert rc == 2 and "argument 'out\\x00' holds a NUL byte" in err
    from recgen import load
    from recgen.core.errors import InputError

    with pytest.raises(InputError, match="cannot hold a NUL byte"):
        load("drive\x00.toml")
    assert _listing(tmp_path) == []
