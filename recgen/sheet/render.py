"""Render the coefficient sheet (``sheet.html``, ``sheet.md``) from a finished context.

Templates only render: every number reaches them as text formatted here or in
:mod:`recgen.sheet.context`, every decision (fits / does not fit, verdicts,
pass / fail) is made in Python. The Jinja environment follows the project
rule (StrictUndefined, trim_blocks, lstrip_blocks, keep_trailing_newline);
recgen/codegen has no shared environment for the sheet to reuse, so this
module keeps its own, loading from the same ``templates/`` folder.

The context is a plain mapping with these keys (all values already text
unless stated):

``title``; ``drive`` {name, config_name, config_sha256, recgen_version,
design_sha256, status ("PASS" | "FAIL"), failures [text], warnings [text],
variants [text]}; ``glance`` [{filter, variant, crc32, sample_time,
dc_gain}]; ``inputs``
[{key, as_written, per_unit}]; ``statistics`` [{name, value, note}];
``delay_budget`` {available (bool), terms [{name, source, value}], total,
uses [{name, value, note}]};
``campbell`` {available (bool), reason, base_hz, base_rpm, pole_pairs, lines
[{label, resonance_hz, damping, rows [{harmonic, electrical_hz, speed_pu,
speed_rpm, flag}]}]}; ``filters`` [{title, prefix, role, summary [{name,
value}], zpk {gain, zeros [text], poles [text]}, drive_form {sections
[{index, kind, fits (bool), numerator_hz, numerator_damping,
denominator_hz, denominator_damping, note}], gain, notes [text]},
difference_equation [text], tables [{variant, same_as ("" or the variant
whose identical table is shown), crc32, structure, note,
rows [{section, name, value, integer, q_format, shift}]}], plots}];
``loops`` [{compensation, rates, stable, stable_exact, pairs, rigid_body,
gain_margin, phase_margin, verdict, ok (bool)}]; ``plots`` [{title, svg,
caption}]; ``verification`` {available (bool), reason, rows [{filter,
variant, bit_exact, samples, max_error, max_lsb, rms_error, rms_lsb, fr_db,
fr_deg, overflow, overflow_note, headroom, limit_cycle, limit_note, ok (bool)}],
notes [text]}.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping

import jinja2

from recgen.io.resources import templates_dir

__all__ = [
    "environment",
    "render_sheet",
    "SHEET_TEMPLATES",
    "fmt",
    "fmt_complex",
    "fmt_hex32",
    "md_text",
    "md_code",
]

#: Output file -> template, one template per emitted file.
SHEET_TEMPLATES = {"sheet.html": "sheet.html.j2", "sheet.md": "sheet.md.j2"}

_ENV: jinja2.Environment | None = None


def environment() -> jinja2.Environment:
    """The sheet's Jinja environment (strict: a missing key is an error, not a blank)."""
    global _ENV
    if _ENV is None:
        _ENV = jinja2.Environment(
            loader=jinja2.FileSystemLoader(str(templates_dir())),
            undefined=jinja2.StrictUndefined,
            trim_blocks=True,
            lstrip_blocks=True,
            keep_trailing_newline=True,
            autoescape=jinja2.select_autoescape(
                enabled_extensions=("html.j2",), default_for_string=False
            ),
        )
        _ENV.filters["md"] = md_text
        _ENV.filters["mdcode"] = md_code
    return _ENV


_MD_SPECIAL = re.compile(r"([\\|*<`])|(?<!\w)_|_(?!\w)")


def md_text(text: object) -> str:
    """Text for a Markdown paragraph or table cell: GFM specials escaped, one line.

    Escapes backslash, ``|`` (a cell break), ``*`` and ``<`` and ``` ` ```,
    and ``_`` where it could open or close emphasis (not inside words, so
    ``rec.damping_floor`` stays readable in the plain-text file).
    """
    one_line = " ".join(str(text).split())
    return _MD_SPECIAL.sub(lambda m: "\\" + m.group(0), one_line)


def md_code(text: object) -> str:
    """Text for a Markdown code span inside a table cell (only ``|`` needs escaping)."""
    return " ".join(str(text).split()).replace("`", "'").replace("|", "\\|")


def render_sheet(context: Mapping[str, object]) -> dict[str, str]:
    """``{"sheet.html": text, "sheet.md": text}`` rendered from ``context``."""
    env = environment()
    return {out: env.get_template(name).render(**context) for out, name in SHEET_TEMPLATES.items()}


def fmt(x: float | None, digits: int = 4, unit: str = "") -> str:
    """A number with ``digits`` significant figures (no exponent for ordinary sizes)."""
    if x is None:
        return "-"
    x = float(x)
    if math.isnan(x):
        return "n/a"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if x == 0:
        text = "0"
    elif 1e-4 <= abs(x) < 1e7:
        decimals = max(0, digits - 1 - int(math.floor(math.log10(abs(x)))))
        text = f"{x:.{decimals}f}"
        if "." in text:
            text = text.rstrip("0").rstrip(".")
    else:
        text = f"{x:.{digits - 1}e}"
    return f"{text} {unit}".rstrip() if unit else text


def fmt_complex(z: complex, digits: int = 5) -> str:
    """``a +/- bj`` for one root (conjugates shown once by the caller)."""
    z = complex(z)
    if abs(z.imag) <= 1e-12 * max(1.0, abs(z)):
        return fmt(z.real, digits)
    sign = "+" if z.imag >= 0 else "-"
    return f"{fmt(z.real, digits)} {sign} {fmt(abs(z.imag), digits)}j"


def fmt_hex32(value: int) -> str:
    """CRC-32 as the C header writes it: ``0x`` and eight upper-case hex digits."""
    return f"0x{value & 0xFFFFFFFF:08X}"
