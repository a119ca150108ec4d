"""One typed result per verification check, and the sentence a failed check prints.

Each check of :mod:`recgen.verify.filter_checks` returns a :class:`Check`:
its name, what was measured, the bound,
the formula the bound comes from, the verdict, and (when it failed) one
sentence for the reader of stderr and of the coefficient sheet: the filter,
the variant, the check, measured value and bound in pu (and in LSB for fixed
point), what it means and what to change. The JSON report keeps the numbers;
the sentence is for people.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Check", "MEANING", "CHANGE", "make_check", "pu_text", "sentence"]


def pu_text(value_pu: float | None, lsb_pu: float | None = None) -> str:
    """``"7.5e-15 pu"``, or ``"3.1e-05 pu (1 LSB)"`` for fixed point (``lsb_pu`` given)."""
    if value_pu is None or not math.isfinite(value_pu):
        return "n/a"
    text = f"{value_pu:.3g} pu"
    if lsb_pu:
        text += f" ({value_pu / lsb_pu:.3g} LSB)"
    return text


def sentence(name: str, variant: str, check: str, what: str, meaning: str, change: str) -> str:
    """``"<filter> [<variant>] <check>: <what>; <meaning>. <change>."`` as one sentence."""
    text = f"{name} [{variant}] {check}: {what}; {meaning}"
    return text.rstrip(".") + f". {change.rstrip('.')}."


@dataclass(frozen=True)
class Check:
    """The verdict of one verification check of one filter.

    Parameters
    ----------
    name : str
        The check's key in ``verify.json`` ``checks`` (``"fr"``, ``"limit_cycle"`` ...).
    measured : float or None
        What was measured (pu, dB, a count: see ``formula``); None when nothing could be.
    bound : float or None
        The derived bound ``measured`` is held against.
    formula : str
        Where the bound comes from, or what is counted.
    verdict : bool
        True when the check passed.
    sentence : str
        Empty when passed; else one sentence: filter, variant, check, what was
        measured against what, what it means and what to change.
    details : Mapping
        Numbers the JSON report keeps beyond the verdict (not part of equality).
    """

    name: str
    measured: float | None
    bound: float | None
    formula: str
    verdict: bool
    sentence: str = ""
    details: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready record (``details`` left out: the report keeps them under their keys)."""
        return {
            "name": self.name,
            "measured": _plain(self.measured),
            "bound": _plain(self.bound),
            "formula": self.formula,
            "verdict": self.verdict,
            "sentence": self.sentence,
        }


def _plain(value: Any) -> float | int | None:
    """A number as a plain Python int or float (numpy scalars included)."""
    if value is None or isinstance(value, bool):
        return value
    if isinstance(value, int) or (hasattr(value, "dtype") and value.dtype.kind in "iu"):
        return int(value)
    return float(value)


def make_check(
    filter_name: str,
    variant: str,
    name: str,
    verdict: bool,
    what: str,
    *,
    measured: float | None = None,
    bound: float | None = None,
    formula: str = "",
    meaning: str = "",
    change: str = "",
    details: Mapping[str, Any] | None = None,
) -> Check:
    """A :class:`Check`, with its :func:`sentence` when ``verdict`` is false.

    Parameters
    ----------
    filter_name, variant : str
        The filter and variant the sentence names.
    name : str
        The check.
    verdict : bool
        Passed or not.
    what : str
        What was measured against what, for the sentence.
    measured, bound, formula
        See :class:`Check`.
    meaning, change : str, optional
        What a failure means and what to change; default :data:`MEANING` and
        :data:`CHANGE` of ``name``.
    details : Mapping, optional
        See :class:`Check`.

    Returns
    -------
    Check
    """
    verdict = bool(verdict)
    text = ""
    if not verdict:
        text = sentence(
            filter_name, variant, name, what, meaning or MEANING[name], change or CHANGE[name]
        )
    return Check(name, measured, bound, formula, verdict, text, dict(details or {}))


#: What a failed check means, and what to change (for the checks that give none).
MEANING = {
    "files": "the folder is not what recgen generated",
    "compile": "the generated C does not build under the strict flags",
    "crc32": "the coefficient table compiled is not the one the manifest describes",
    "defines": "the header's sample time or full scales disagree with the manifest",
    "compilers_agree": "the C's result depends on the compiler (undefined or "
    "implementation-defined behaviour, or floating-point contraction)",
    "bit_exact": "the compiled C does not compute what the integer model of docs/arithmetic.md "
    "computes",
    "error_bound": "the output is far from the float64 design, more than rounding explains",
    "fr": "the compiled filter's frequency response departs from the discrete design",
    "overflow_free": "some input within full scale could overflow an accumulator or a section",
    "bounds_hold": "a node went beyond the bound the overflow proof computed for it",
    "worst_case_reach": "the worst-case input did not reach its node's bound, so the proof "
    "was not exercised",
}
CHANGE = {
    "files": "recgen generate writes the folder again; do not edit generated files",
    "compile": "see the compiler log above; report it as a recgen bug with the drive file",
    "crc32": "recgen generate writes the folder again; do not edit generated files",
    "defines": "regenerate the folder with recgen generate",
    "compilers_agree": "report it as a recgen bug with the drive file and both compiler versions",
    "bit_exact": "report it as a recgen bug with the drive file",
    "error_bound": "use a wider word (q31) or lower the input full scale "
    "(rec.input_full_scale) so that the signal uses more of the word",
    "fr": "use a wider word (q31 instead of q15), or move the filter's poles away from the "
    "unit circle (less sharp notch, shorter sample time)",
    "overflow_free": "raise rec.output_full_scale or lower rec.input_full_scale",
    "bounds_hold": "report it as a recgen bug with the drive file",
    "worst_case_reach": "report it as a recgen bug with the drive file",
}
