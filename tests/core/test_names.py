"""recgen.core.names' drive-name rule, and the drive names identify makes from trace file names.

identify names a drive after its trace (``true.csv`` -> ``drive_true``); the
name must pass the very rule ``[drive] name`` is checked by
(:func:`recgen.core.names.drive_name_problem`), so the keywords of C23 are spelled
out here, from the standard (ISO/IEC 9899:2024, 6.4.1), not from recgen.
"""

from __future__ import annotations

import pytest

from recgen.config import parse_config
from recgen.core.names import MAX_DRIVE_NAME_LENGTH, drive_name_problem
from recgen.identify.report import drive_name_for
from recgen.io.resources import example_config

#: C23's keywords in lower case (6.4.1), and main: none may name a drive as it is.
C23_KEYWORDS = """alignas alignof auto bool break case char const constexpr continue default do
double else enum extern false float for goto if inline int long nullptr register restrict return
short signed sizeof static static_assert struct switch thread_local true typedef typeof
typeof_unqual union unsigned void volatile while main""".split()
#: Those identify's own list did not have (issue 22): it gave them back unchanged.
DRIFTED = ("true", "bool", "alignas", "static_assert", "nullptr")


@pytest.mark.parametrize("keyword", C23_KEYWORDS)
def test_a_keyword_is_refused_as_a_drive_name_and_identify_prefixes_it(keyword):
    assert drive_name_problem(keyword) is not None
    name = drive_name_for(keyword)
    assert name == f"drive_{keyword}"
    assert drive_name_problem(name) is None


@pytest.mark.parametrize("stem", DRIFTED)
def test_the_drive_file_identify_writes_for_a_keyword_trace_loads(stem):
    text = example_config("lab_15hp").read_text(encoding="utf-8")
    text = text.replace('name = "lab_15hp"', f'name = "{drive_name_for(stem)}"', 1)
    assert parse_config(text, f"{stem}.toml").name == f"drive_{stem}"


def test_identify_names_fit_the_drive_name_length():
    """34 = 40 (the longest C prefix) - len("_notch"), the longer role suffix."""
    assert MAX_DRIVE_NAME_LENGTH == 40 - len("_notch") == 34
    name = drive_name_for("x" * 60)
    assert name == "x" * 34 and drive_name_problem(name) is None
    assert drive_name_problem("x" * 35) is not None
    assert drive_name_for("recgen trace") == "drive_recgen_trace"
