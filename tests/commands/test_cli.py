"""The CLI dispatcher: ``recgen --help`` must not import the numerical stack (fast start-up)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from recgen import __version__
from recgen.cli import COMMANDS, main

#: Packages that take seconds to import together; only a command's run() may need them.
HEAVY = ("numpy", "scipy", "control", "slycot", "pint", "pydantic", "matplotlib", "jinja2", "cffi")

_PROBE = """
import json, sys
import recgen.cli
recgen.cli._build_parser()
print(json.dumps(sorted({m.split('.')[0] for m in sys.modules} & set(json.loads(sys.argv[1])))))
"""


def test_parser_imports_nothing_heavy():
    """Building the whole parser (every command's register()) imports none of HEAVY."""
    out = subprocess.run(
        [sys.executable, "-c", _PROBE, json.dumps(HEAVY)],
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    )
    assert json.loads(out.stdout) == []


def test_version_and_help(capsys):
    """--version prints the package version; --help lists every command; both exit 0."""
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"recgen {__version__}"
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert all(name in text for name in COMMANDS)


@pytest.mark.parametrize("argv", [[], ["nonsense"], ["design", "--no-such-flag"]])
def test_usage_errors_exit_2(argv, capsys):
    """argparse mistakes exit 2 with a one-line message, no traceback."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "recgen: error:" in err and "Traceback" not in err
