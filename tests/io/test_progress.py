"""Progress lines on stderr for the long commands, and ``--quiet`` on every command."""

from __future__ import annotations

import io
import re

import pytest

from recgen.cli import COMMANDS, _build_parser, main
from recgen.io.progress import Progress


def test_every_command_takes_quiet():
    parser = _build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name in COMMANDS:
        opts = {o for a in sub.choices[name]._actions for o in a.option_strings}
        assert {"-q", "--quiet"} <= opts, name


def test_stage_lines_and_quiet():
    out = io.StringIO()
    p = Progress(out, total=2, command="design")
    with p.stage("load"):
        pass
    with pytest.raises(RuntimeError), p.stage("work"):
        raise RuntimeError("boom")
    lines = out.getvalue().splitlines()
    assert re.match(r"recgen design \[1/2\] load +\d+\.\d\d s$", lines[0])
    assert lines[1].startswith("recgen design [2/2] work") and lines[1].endswith("(failed)")
    quiet = io.StringIO()
    q = Progress(quiet, total=1, quiet=True)
    with q.stage("x"):
        pass
    assert quiet.getvalue() == "" and "x" in q.times


def test_design_reports_stages_unless_quiet(lab_design, capsys):
    # the session's lab design (conftest.py, shared with test_design_cli): its stderr
    assert lab_design["rc"] == 0
    err = lab_design["err"]
    assert re.search(r"recgen design \[1/2\] load and validate the drive", err)
    assert re.search(r"recgen design \[2/2\] design and vet", err)
    assert main(["design", "--json", "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_counter_prints_a_line_per_tenth_off_a_terminal():
    import io

    from recgen.io.progress import Counter

    buf = io.StringIO()
    c = Counter(20, 0, command="sweep", unit="draws", stream=buf)
    for _ in range(20):
        c.step()
    lines = buf.getvalue().splitlines()
    assert [ln.split(",")[0] for ln in lines] == [
        f"recgen sweep: {k}/20 draws" for k in range(2, 21, 2)
    ]
    quiet = io.StringIO()
    Counter(5, 3, quiet=True, stream=quiet).step()
    assert quiet.getvalue() == ""
