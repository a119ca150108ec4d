"""A continuous filter in the form drives accept: sections of unity DC gain, in Hz and damping.

SINAMICS' current-setpoint "general second-order filter" and ABB's
resonance-frequency-elimination filter take numerator and denominator
natural frequency and damping. :func:`drive_sections` splits a
:class:`~recgen.core.filters.ContinuousFilter` into such sections and says plainly
which one does not fit (negative gain, a zero at DC, a first-order leftover,
a right-half-plane zero). The coefficient sheet (:mod:`recgen.sheet`) shows
them and :mod:`recgen.vendor` fills the vendors' parameter sets from them,
so the form sits below both.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from recgen.core.filters import ContinuousFilter

__all__ = ["DriveSection", "drive_sections"]

#: Relative tolerance under which a root counts as real or as sitting at s = 0.
_TOL = 1e-9


@dataclass(frozen=True)
class DriveSection:
    """One continuous section in the drive's general second-order form.

    ``H(s) = (s^2/wn^2 + 2 zn s/wn + 1) / (s^2/wd^2 + 2 zd s/wd + 1)`` with
    frequencies in Hz; ``fits`` says whether a drive's filter entry can hold
    it, ``note`` says why not or how to enter it.
    """

    index: int
    kind: str  # "general", "lowpass2", "lowpass1", "highpass1", "other"
    fits: bool
    numerator_hz: float | None
    numerator_damping: float | None
    denominator_hz: float | None
    denominator_damping: float | None
    note: str
    zeros: tuple[complex, ...]
    poles: tuple[complex, ...]


def _groups(roots: Sequence[complex]) -> list[tuple[complex, ...]]:
    """Split roots into conjugate pairs and real roots (real ones paired by size)."""
    roots = [complex(r) for r in roots]
    complex_up = sorted(
        (r for r in roots if abs(r.imag) > _TOL * max(1.0, abs(r)) and r.imag > 0),
        key=lambda r: (abs(r), r.real),
    )
    reals = sorted((r.real for r in roots if abs(r.imag) <= _TOL * max(1.0, abs(r))), key=abs)
    groups: list[tuple[complex, ...]] = [(r, r.conjugate()) for r in complex_up]
    while len(reals) >= 2:
        a, b = reals.pop(0), reals.pop(0)
        groups.append((complex(a), complex(b)))
    if reals:
        groups.append((complex(reals[0]),))
    return groups


def _natural(group: tuple[complex, ...]) -> tuple[float, float]:
    """Natural frequency (rad/s) and damping of ``s^2 - (r1+r2) s + r1 r2``."""
    if len(group) == 1:
        return abs(group[0].real), math.copysign(1.0, -group[0].real)
    prod = (group[0] * group[1]).real
    total = (group[0] + group[1]).real
    if prod <= 0:
        return math.sqrt(abs(prod)), float("nan")
    wn = math.sqrt(prod)
    return wn, -total / (2.0 * wn)


def _pair_zeros(
    pole_groups: list[tuple[complex, ...]], zero_groups: list[tuple[complex, ...]]
) -> list[tuple[tuple[complex, ...], tuple[complex, ...]]]:
    """Give each pole group the zero group nearest in natural frequency.

    Pole pairs closest to the imaginary axis (highest Q) choose first, the
    usual rule for second-order sections; two-zero groups go to two-pole
    groups first.
    """
    order = sorted(
        range(len(pole_groups)),
        key=lambda i: (-len(pole_groups[i]), -_q_of(pole_groups[i])),
    )
    free = list(zero_groups)
    assigned: dict[int, tuple[complex, ...]] = {}
    for i in order:
        if not free:
            assigned[i] = ()
            continue
        wp = _natural(pole_groups[i])[0]
        size = len(pole_groups[i])
        fitting = [z for z in free if len(z) <= size] or free
        best = min(
            fitting,
            key=lambda z: (-len(z), abs(math.log((_natural(z)[0] or 1e-12) / (wp or 1e-12)))),
        )
        free.remove(best)
        assigned[i] = best
    if free:  # more zero groups than pole groups: improper, keep them visible
        assigned[max(assigned) if assigned else 0] += tuple(r for z in free for r in z)
    return [(assigned.get(i, ()), pole_groups[i]) for i in range(len(pole_groups))]


def _q_of(group: tuple[complex, ...]) -> float:
    if len(group) == 1:
        return 0.0
    wn, zeta = _natural(group)
    return 1.0 / max(abs(zeta), 1e-12) if math.isfinite(zeta) else 0.0


def _hz(w: float) -> float:
    return w / (2.0 * math.pi)


def drive_sections(filt: ContinuousFilter) -> tuple[tuple[DriveSection, ...], float, list[str]]:
    """Continuous sections in the drive form, the remaining gain, and filter-level notes.

    Each section without a zero at DC has unity DC gain, a DC-blocking one
    unity high-frequency gain; the returned gain is what is left (the
    filter's DC gain when no section blocks DC). Sections are ordered by
    denominator natural frequency.
    """
    pole_groups = sorted(_groups(filt.poles), key=lambda g: _natural(g)[0])
    zero_groups = _groups(filt.zeros)
    pairs = _pair_zeros(pole_groups, zero_groups)
    sections: list[DriveSection] = []
    gain = float(filt.gain)
    for k, (zeros, poles) in enumerate(pairs, start=1):
        wd, zd = _natural(poles)
        at_dc = [z for z in zeros if abs(z) <= _TOL * max(1.0, wd)]
        rhp = [z for z in zeros if z.real > _TOL * max(1.0, abs(z))]
        # normalise: drive sections have unity DC gain
        den_dc = float(np.prod([-p for p in poles]).real)
        num_dc = float(np.prod([-z for z in zeros]).real) if zeros else 1.0
        kind, fits, note, wn, zn = _classify(zeros, poles, wd, bool(at_dc), bool(rhp))
        if not at_dc:  # unity DC gain; a DC-blocking section keeps unity HF gain
            gain *= num_dc / den_dc
        sections.append(
            DriveSection(
                index=k,
                kind=kind,
                fits=fits,
                numerator_hz=_hz(wn) if wn is not None else None,
                numerator_damping=zn,
                denominator_hz=_hz(wd) if len(poles) == 2 else None,
                denominator_damping=zd if len(poles) == 2 else None,
                note=note,
                zeros=tuple(zeros),
                poles=tuple(poles),
            )
        )
    return tuple(sections), gain, _filter_notes(sections, gain)


def _classify(
    zeros: tuple[complex, ...], poles: tuple[complex, ...], wd: float, at_dc: bool, rhp: bool
) -> tuple[str, bool, str, float | None, float | None]:
    """(kind, fits a drive's second-order block, note, numerator w, numerator damping)."""
    wn = zn = None
    if len(poles) == 2 and len(zeros) == 2 and not at_dc and not rhp:
        wn, zn = _natural(zeros)
        zn = zn + 0.0  # no "-0" on the sheet
        if math.isfinite(zn):
            kind, fits, note = "general", True, "enter as a general second-order filter"
        else:
            kind, fits, note = "other", False, "zeros of opposite sign: no drive form"
    elif len(poles) == 2 and not zeros:
        kind, fits = "lowpass2", True
        note = "second-order low pass: enter as PT2 low pass (or numerator frequency >> fs/2)"
    elif len(poles) == 1 and not zeros:
        kind, fits = "lowpass1", False
        note = (
            f"first-order leftover {_hz(wd):.4g} Hz low pass: does not fit a second-order "
            "entry; use the drive's PT1 low pass if it has one"
        )
    elif at_dc:
        kind, fits = "highpass1" if len(poles) == 1 else "other", False
        note = "zero at DC (DC block): does not fit the unity-DC-gain second-order form"
    elif rhp:
        kind, fits = "other", False
        note = "right-half-plane zero (non-minimum phase): negative numerator damping, no fit"
    else:
        kind, fits = "other", False
        note = f"{len(zeros)} zero(s) over {len(poles)} pole(s): no drive form"
    return kind, fits, note, wn, zn


def _filter_notes(sections: list[DriveSection], gain: float) -> list[str]:
    """What the engineer must know of the filter as a whole: sections the drive cannot
    enter, and a gain outside every filter entry."""
    notes = []
    if sections and not any(s.fits for s in sections):
        notes.append(
            "no section of this filter fits a drive's second-order filter block (the filter "
            "as a whole does not fit): run it as the generated C, or enter the biquad "
            "coefficients below in a tool that takes them"
        )
    elif not all(s.fits for s in sections):
        notes.append(
            "the sections marked NO do not fit a drive's second-order filter block, and the "
            "filter needs every section: use the generated C or the biquad coefficients "
            "below, unless the drive offers the missing block (e.g. a PT1 low pass)"
        )
    if gain < 0:
        notes.append(
            "negative gain: drive filter entries have gain +1; the sign inversion and the "
            f"gain {gain:.6g} must be applied in the signal path (does not fit)"
        )
    elif not math.isclose(gain, 1.0, rel_tol=1e-9):
        notes.append(
            f"the gain {gain:.6g} is not part of a filter entry: apply it as the drive's "
            "scaling of this signal"
        )
    return notes
