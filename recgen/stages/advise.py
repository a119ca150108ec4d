"""Advice that works: try each candidate fix on the drive file, keep those that help.

A failing design's sentence says what to try; this stage makes that a
promise. For every :class:`recgen.core.advice.Failure` it proposes single-field
changes of the drive file (by the kind of check that failed and the drive's
own values), applies each to the drive file's text (tomlkit, so the file a
user would edit), designs and vets the changed drive the way the build does,
and keeps the changes that improve the failing figure, best first, each with
the figure it reaches. A candidate that does not help is dropped; when none
helps the failure says so instead of advising a guess.

It sits above the pipeline (it re-runs design and vetting) and is called by
``recgen design`` and ``recgen build`` only when something failed.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TypedDict

import tomlkit

from recgen.config import parse_config
from recgen.core.advice import Failure, Figure, Fix
from recgen.core.drive import Drive
from recgen.core.errors import DesignError, InputError
from recgen.design import (
    Design,
    control_chart,
    design_drive,
    design_notch,
    design_rec_as_configured,
    least_damping,
    vet_drive,
    vet_multimass,
)
from recgen.design.delay_budget import delay_budget
from recgen.pipeline import make_build
from recgen.vetting import sampled_figure

__all__ = ["candidate_fixes", "apply_fix", "figure_of", "advise", "drive_text"]


#: The design a candidate is judged by skips what no failure figure reads.
class _QuickDesign(TypedDict):
    """The keyword arguments of a trial :func:`recgen.design.design_drive`."""

    robustness_points: int
    draws: int


#: A trial design: the fewest robustness points and chart draws a figure needs.
_QUICK: _QuickDesign = {"robustness_points": 3, "draws": 3}


def _sig(x: float, digits: int = 3) -> float:
    """``x`` to ``digits`` significant figures (a value a person types)."""
    if x == 0.0 or not math.isfinite(x):
        return x
    return round(x, digits - 1 - int(math.floor(math.log10(abs(x)))))


def _ms(seconds: float) -> str:
    return f"{_sig(seconds * 1e3, 3):g} ms"


def _rad_s(w: float) -> str:
    return f"{_sig(w, 3):g} rad/s"


def _speed_rates_lower(drive: Drive, why: str) -> list[Fix]:
    """Lower the speed-loop rates by 20 %: the configured inner or outer rate (kept in order)."""
    reg = drive.speed_regulator
    if reg.kind == "work_torque" and reg.closed_loop is not None:
        return [Fix("speed_regulator.closed_loop", "lower", _rad_s(0.8 * reg.closed_loop), why)]
    out = [Fix("speed_regulator.outer", "lower", _rad_s(0.8 * reg.outer), why)]
    if reg.outer < 0.8 * reg.inner:
        out.append(Fix("speed_regulator.inner", "lower", _rad_s(0.8 * reg.inner), why))
    return out


def _design_delay_raise(drive: Drive) -> list[Fix]:
    """Design the REC for half a sample more delay, without changing the vetted plant."""
    if not hasattr(drive.rec, "design_delay"):
        return []

    now = delay_budget(drive).design_delay_s
    return [
        Fix(
            "rec.design_delay",
            "raise",
            _ms(now + 0.5 * drive.rec.sample_time),
            "design for more delay than the plant has (the thesis' advice); the vetted plant "
            "keeps its own delay",
        )
    ]


def candidate_fixes(drive: Drive, failure: Failure) -> list[Fix]:
    """Single-field changes worth trying for ``failure``, from the drive's own values."""
    comp = failure.subject.get("compensation") or failure.subject.get("role")
    rec, notch = drive.rec, drive.notch
    out: list[Fix] = []
    if failure.kind == "nyquist":
        return _nyquist_fixes(drive, comp)
    if failure.kind == "simulation":
        # the sensor fixes the failure carries (recgen.design.sensors), then the sentence's
        # own: less REC authority, slower speed loops
        out += list(failure.fixes)
        if comp == "rec":
            out.append(
                Fix("rec.output_gain", "lower", _sig(0.8 * rec.output_gain), "less REC authority")
            )
        return out + _speed_rates_lower(drive, "slower speed loops")
    if failure.kind not in ("loop", "sampled", "chart"):
        return out
    if comp == "rec":
        out += _rec_loop_fixes(drive, failure)
    elif comp == "notch" and notch.kind == "notch":
        out += _notch_loop_fixes(drive)
    out += _speed_rates_lower(drive, "slower speed loops")
    return out


def _nyquist_fixes(drive: Drive, comp: str | None) -> list[Fix]:
    """A filter too slow for its own resonance: sample faster (the REC: or slow it down)."""
    rec, notch = drive.rec, drive.notch
    out: list[Fix] = []
    if comp == "rec":
        out.append(Fix("rec.sample_time", "lower", _ms(0.5 * rec.sample_time), "faster REC"))
        if rec.ltr_q is not None:
            out.append(Fix("rec.ltr_q", "lower", _sig(0.5 * rec.ltr_q), "slower estimator"))
        out.append(
            Fix(
                "rec.target_damping",
                "lower",
                _sig(max(0.05, rec.target_damping - 0.05)),
                "a slower REC",
            )
        )
    else:
        out.append(Fix("notch.sample_time", "lower", _ms(0.5 * notch.sample_time), "faster notch"))
    return out


def _rec_loop_fixes(drive: Drive, failure: Failure) -> list[Fix]:
    """The REC's loop fails: less authority, more damping, another LTR weight, less delay
    designed for, and for the sampled loop the sampled design or a faster REC."""
    rec = drive.rec
    out: list[Fix] = []
    out.append(Fix("rec.output_gain", "lower", _sig(0.8 * rec.output_gain), "less REC authority"))
    if rec.target_damping <= 0.85:
        out.append(
            Fix(
                "rec.target_damping",
                "raise",
                _sig(rec.target_damping + 0.05),
                "more damping designed in",
            )
        )
    if rec.ltr_q is not None:
        out.append(Fix("rec.ltr_q", "lower", _sig(0.5 * rec.ltr_q), "another LTR weight"))
        out.append(Fix("rec.ltr_q", "raise", _sig(2.0 * rec.ltr_q), "another LTR weight"))
    out += _design_delay_raise(drive)
    if failure.kind == "sampled" and getattr(rec, "design", "continuous") == "continuous":
        out.append(
            Fix(
                "rec.design",
                "set",
                "discrete",
                "design on the sampled plant the drive runs (exact hold and delay)",
            )
        )
    if failure.kind == "sampled":
        out.append(
            Fix(
                "rec.sample_time",
                "lower",
                _ms(0.5 * rec.sample_time),
                "less hold latency in the REC",
            )
        )
    return out


def _notch_loop_fixes(drive: Drive) -> list[Fix]:
    """The notch's loop fails: move it under the resonance, or widen it."""
    notch = drive.notch
    out: list[Fix] = []
    w0 = drive.mechanics.resonance
    if notch.frequency > 0.95 * w0:
        out.append(
            Fix(
                "notch.frequency",
                "lower",
                _rad_s(0.95 * notch.frequency),
                "under-estimate the resonance",
            )
        )
    else:
        out.append(
            Fix(
                "notch.frequency",
                "raise",
                _rad_s(min(0.975 * w0, 1.1 * notch.frequency)),
                f"closer under the resonance ({w0:.4g} rad/s)",
            )
        )
    if notch.denominator_damping <= 0.85:
        out.append(
            Fix(
                "notch.denominator_damping",
                "raise",
                _sig(notch.denominator_damping + 0.1),
                "a wider notch",
            )
        )
    return out


#: The failure kinds whose figure :func:`figure_of` reads from a design of its own.
_OWN_FIGURES = frozenset({"nyquist", "loop", "chart", "sampled"})

#: How many steps of one change are tried when the first helps but does not pass.
LADDER_STEPS = 3


def _next_value(fix: Fix, first: Fix, step: int, drive: Drive) -> float | str | None:
    """The ``step``-th value (0 = the candidate's own) of ``first``'s change, same direction.

    A change that helps but does not reach the limit is taken further in the same
    direction: the ratio (or the increment) of its first step applied again.
    """
    if step == 0:
        return first.value
    current = _current(drive, first.field)
    if current is None:
        return None
    if first.direction == "set":
        return None  # a choice: one step
    v0, unit = _number_and_unit(first.value)
    if v0 is None:
        return None
    if first.field.endswith("damping") or first.field.endswith("_damping"):
        value = v0 + step * (v0 - current)  # damping ratios move by increments
        if not 0.0 < value < 0.95:
            return None
    else:
        if current <= 0.0:
            return None
        value = v0 * (v0 / current) ** step
    value = _sig(value)
    return f"{value:g} {unit}" if unit else value


def _current(drive: Drive, field: str) -> float | None:
    """The drive's present value of ``field`` in the unit recgen's candidates write (ms, rad/s)."""
    section, key = field.split(".", 1)
    obj = {"rec": drive.rec, "notch": drive.notch, "speed_regulator": drive.speed_regulator}.get(
        section
    )
    value = getattr(obj, key, None) if obj is not None else None
    if key == "design_delay" and value is None:
        value = delay_budget(drive).design_delay_s
    if not isinstance(value, (int, float)):
        return None
    return value * 1e3 if key.endswith(("sample_time", "delay")) else float(value)


def _number_and_unit(value: float | str) -> tuple[float | None, str]:
    if isinstance(value, (int, float)):
        return float(value), ""
    number, _, unit = value.partition(" ")
    try:
        return float(number), unit
    except ValueError:
        return None, ""


def apply_fix(text: str, fix: Fix) -> str:
    """The drive file ``text`` with ``fix`` applied (comments and layout kept: tomlkit)."""
    doc = tomlkit.parse(text)
    section, key = fix.field.split(".", 1)
    if section not in doc:
        doc[section] = tomlkit.table()
    doc[section][key] = fix.value
    return tomlkit.dumps(doc)


def _figure_from_design(design: Design, failure: Failure) -> float | None:
    """The failing figure of ``failure`` on another design of the same drive file."""
    comp = failure.subject.get("compensation") or failure.subject.get("role")
    if failure.kind == "nyquist":
        filt = design.rec.filter if comp == "rec" else design.notch.filter
        return float(max(abs(p) for p in filt.poles) / (math.pi / filt.sample_time))
    if failure.kind == "loop":
        plant = failure.subject.get("plant")
        pool = design.vetting if plant == "multi-mass" else design.loops
        for r in pool:
            if r.compensation == comp and r.plant == plant and r.configured:
                return least_damping(r.closed_loop_poles)
        return None
    if failure.kind == "chart":
        chart = design.control_chart
        if chart is None or chart.stability is None or comp is None:
            return None
        ch = chart.charts.get(comp)
        return None if ch is None or ch.unstable_draws is None else ch.unstable_draws / chart.draws
    if failure.kind == "sampled":
        names = failure.subject.get("variants") or []
        for loop, s in zip(design.loops, design.sampled, strict=True):
            if loop.compensation == comp and loop.configured:
                zs = [sampled_figure(s.variants[v]) for v in names if v in s.variants]
                return min(zs) if zs else None
    return None


def _trial_design(drive: Drive, failure: Failure) -> Design:
    """A trial :class:`~recgen.design.Design`: what ``failure``'s figure reads, nothing else.

    The filters and their loops, the multi-mass vetting for a multi-mass
    failure, the control chart (unchecked: the build's sampled check follows)
    for a chart failure; the same functions :func:`recgen.design.design_drive`
    calls, so the figure is the one a full design and build report. A trial
    skips the robustness sweep, the chapter 7 margins and the curves, which no
    figure reads (three to four times faster per candidate). Its ``failures``
    are empty: only the figure is read.
    """
    rec = design_rec_as_configured(drive)
    notch = design_notch(drive)
    loops = vet_drive(drive, rec.filter, rec.derate_inner, notch.filter)
    multimass = failure.subject.get("plant") == "multi-mass"
    vetting = vet_multimass(drive, rec.filter, rec.derate_inner, notch.filter) if multimass else ()
    chart = None
    if failure.kind == "chart":
        chart = control_chart(drive, rec.filter, notch.filter, rec.derate_inner, check=False)
    return Design(
        drive, rec, notch, loops, vetting, robustness=None, warnings=(), failures=(),
        control_chart=chart,
    )  # fmt: skip


#: A figure a later stage computes: ``(changed drive, failure) -> figure or None``.
FigureOf = Callable[[Drive, Failure], "float | None"]


def figure_of(
    drive: Drive, failure: Failure, figures: Mapping[str, FigureOf] | None = None
) -> float | None:
    """Design and vet ``drive`` as the build does and read ``failure``'s figure (None: n/a).

    ``figures``: by failure kind, how a stage above this one (the time simulation,
    :func:`recgen.simulate.verdict.run_figure`) reads its own figure; the caller that
    owns both passes it in (this module may not import that stage).
    """
    figures = figures or {}

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an ill-conditioned trial design is no fix to advise
        try:
            if failure.kind in figures:  # a later stage's figure (the simulation's)
                return figures[failure.kind](drive, failure)
            design: Design | None
            if failure.kind in ("loop", "nyquist", "sampled", "chart"):
                design = _trial_design(drive, failure)
            else:
                design = design_drive(drive, **_QUICK)
            if failure.kind == "sampled":
                design = make_build(drive, design=design).design
            elif failure.kind == "chart":  # the chart samples the f64 sections only
                design = make_build(drive, ("f64",), design=design).design
        except (DesignError, ArithmeticError, ValueError, Warning):
            return None
        return None if design is None else _figure_from_design(design, failure)


def drive_text(drive: Drive) -> str | None:
    """The drive file's text as the user wrote it, when it came from a file."""
    path = Path(drive.config_path) if drive.config_path else None
    if path is None or not path.is_file():
        return None
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None


def _better(figure: Figure, reference: float, after: float | None) -> bool:
    """Whether ``after`` beats ``reference`` the way ``figure`` counts better."""
    return Figure(figure.name, reference, figure.limit, figure.better).improved(after)


def _try(
    fix: Fix,
    failure: Failure,
    drive: Drive,
    text: str,
    cache: dict[tuple[str, str, str], float | None],
    on_try: Callable[[Fix], None] | None,
    figures: Mapping[str, FigureOf] | None,
) -> float | None:
    """The failing figure with ``fix`` applied to the drive file (cached; None: not made)."""
    key = (fix.field, repr(fix.value), str(failure))
    if key not in cache:
        if on_try is not None:
            on_try(fix)
        try:
            changed = parse_config(apply_fix(text, fix), drive.config_path or "<config>")
        except (InputError, ValueError, KeyError, TypeError):
            cache[key] = None
        else:
            cache[key] = figure_of(changed, failure, figures)
    return cache[key]


def advise(
    drive: Drive,
    failures: Sequence[str],
    *,
    text: str | None = None,
    on_try: Callable[[Fix], None] | None = None,
    figures: Mapping[str, FigureOf] | None = None,
) -> tuple[str, ...]:
    """``failures`` with every :class:`Failure`'s fixes tried on the drive file, kept if they help.

    ``text``: the drive file (default: read from ``drive.config_path``). A
    fix whose changed file does not load, or whose design cannot be made, is
    dropped like one that does not improve the figure. Same candidates,
    same order: the result is deterministic. ``figures``: see :func:`figure_of`
    (a failure of a kind with no figure here is tried through it, else left).
    """
    text = text if text is not None else drive_text(drive)
    if text is None:
        return tuple(failures)
    cache: dict[tuple[str, str, str], float | None] = {}
    out: list[str] = []
    readable = _OWN_FIGURES | set(figures or {})
    baseline = _Baseline(drive)
    for failure in failures:
        if not isinstance(failure, Failure) or failure.figure is None:
            out.append(failure)
            continue
        if failure.kind not in readable:  # its figure is a later stage's, not given: untried
            out.append(failure)
            continue
        kept: list[Fix] = []
        candidates = candidate_fixes(drive, failure)
        for first in candidates:
            best: Fix | None = None
            for step in range(LADDER_STEPS):
                value = _next_value(first, first, step, drive)
                if value is None:
                    break
                fix = Fix(first.field, first.direction, value, first.reason)
                after = _try(fix, failure, drive, text, cache, on_try, figures)
                reference = failure.figure.value if best is None else _after(best)
                if not _better(failure.figure, reference, after):
                    break
                meets = failure.figure.meets(after)
                best = Fix(fix.field, fix.direction, value, fix.reason, after, meets)
                if meets:
                    break
            if best is not None:
                kept.append(best)
        kept = [_with_side_effects(f, drive, text, baseline) if f.meets_limit else f for f in kept]
        better = failure.figure.better == "higher"
        kept.sort(key=lambda f: (not f.meets_limit, bool(f.side_effects), _after(f, better)))
        tried = (
            f"tried {len(candidates)} single-field changes; {len(kept)} improve "
            f"{failure.figure.name} ({failure.figure.value:.3g})"
            if kept
            else f"tried {len(candidates)} single-field changes and none improves "
            f"{failure.figure.name} ({failure.figure.value:.3g}): the drive needs a change "
            "recgen cannot choose alone (sensors, sample times, the plant itself)"
        )
        out.append(failure.with_fixes(tuple(kept), tried))
    return tuple(out)


def _after(fix: Fix, higher_is_better: bool = False) -> float:
    """A kept fix's figure after it (one that improves always has one), as a sort key."""
    if fix.figure_after is None:
        raise ValueError(f"the fix of {fix.field} was kept without its figure")
    return -fix.figure_after if higher_is_better else fix.figure_after


def _headline(finding: str) -> str:
    """What a failure or warning is about, without its figures (to tell new ones from old)."""
    if isinstance(finding, Failure):
        return f"{finding.kind}: {sorted(finding.subject.items())}"
    return str(finding).split(":", 1)[0]


def _under_floor(warning: str) -> bool:
    return "under rec.damping_floor" in warning and not warning.startswith(("notch", "none"))


def _findings(drive: Drive) -> str | tuple[tuple[str, ...], tuple[str, ...]]:
    """(failures, warnings) of ``drive``'s full design and build, or why it cannot be made."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            design = design_drive(drive, robustness_points=3, chart_stability="sampled")
            vetted = make_build(drive, design=design).design
    except (DesignError, ArithmeticError, ValueError) as exc:
        return f"the full design and build of the changed drive cannot be made: {exc}"
    vetted = vetted if vetted is not None else design  # make_build vets: it has its design
    return vetted.failures, vetted.warnings


class _Baseline:
    """The original drive's findings, made once and only when a fix needs them."""

    def __init__(self, drive: Drive) -> None:
        self.drive = drive
        self._headlines: set[str] | None = None

    def headlines(self) -> set[str]:
        if self._headlines is None:
            found = _findings(self.drive)
            fails, warns = ((), ()) if isinstance(found, str) else found
            self._headlines = {_headline(f) for f in (*fails, *warns)}
        return self._headlines


def _with_side_effects(fix: Fix, drive: Drive, text: str, baseline: _Baseline) -> Fix:
    """``fix`` with what its full design and build show newly failing (or a REC loop newly
    under the damping floor), so a fix that passes one check by breaking another says so."""
    try:
        changed = parse_config(apply_fix(text, fix), drive.config_path or "<config>")
    except (InputError, ValueError, KeyError, TypeError):
        return fix
    found = _findings(changed)
    if isinstance(found, str):  # it fixes one check and cannot be built whole: say so
        return dataclasses.replace(fix, side_effects=(found,))
    fails, warns = found
    before = baseline.headlines()
    new = [str(f) for f in fails if _headline(f) not in before]
    new += [w for w in warns if _under_floor(w) and _headline(w) not in before]
    return dataclasses.replace(fix, side_effects=tuple(new))


def advise_error(drive: Drive, error: DesignError, *, text: str | None = None) -> DesignError:
    """``error`` (a DesignError) with its fixes tried: kept when the design can then be made.

    Returns a DesignError whose message ends with the fixes that work (or says
    none of them does) and whose ``fixes`` are those, ``figure_after`` 1.0
    meaning "the design can be made"; the error as it was when it has no fixes
    or the drive file cannot be read.
    """
    fixes = tuple(getattr(error, "fixes", ()))
    text = text if text is not None else drive_text(drive)
    if not fixes or text is None:
        return error
    kept = []
    for fix in fixes:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # an ill-conditioned trial design is no fix
            try:
                design_drive(parse_config(apply_fix(text, fix), drive.config_path), **_QUICK)
            except (DesignError, InputError, ArithmeticError, ValueError, KeyError, TypeError):
                continue
            except Warning:
                continue
        kept.append(Fix(fix.field, fix.direction, fix.value, fix.reason, 1.0, True))
    if kept:
        tail = "; tried on this drive file, the design can be made with: " + "; or ".join(
            f.sentence() for f in kept
        )
    else:
        tail = f"; recgen tried {len(fixes)} change(s) and the design still cannot be made"
    return DesignError(f"{error}{tail}", fixes=tuple(kept))
