"""The regulator, ``[rec]`` and ``[notch]`` sections -> the per-unit specs of a Drive.

What several keys say together is checked here: a speed loop inside the
torque regulator's bandwidth, a sample time below the Nyquist limit of the
resonance, a notch preset or its dampings (not both).
"""

from __future__ import annotations

import math
from typing import Any

from recgen.config.fields import _present, _Section
from recgen.config.problems import _Problems, _require
from recgen.config.sections import (
    ChartSection,
    NotchSection,
    RecSection,
    SpeedRegulatorSection,
    TorqueRegulatorSection,
)
from recgen.core.drive import (
    NOTCH_PRESETS,
    PRESET_FREQUENCY_FACTOR,
    ChartSpec,
    NotchSpec,
    RecSpec,
    SpeedRegulator,
    TorqueRegulator,
    TwoInertia,
)

#: ``[torque_regulator] damping`` of an ``order = 2`` regulator when the file gives none.
DEFAULT_REGULATOR_DAMPING = 0.7


def _torque_regulator(problems: _Problems, sec: TorqueRegulatorSection) -> TorqueRegulator | None:
    """TorqueRegulator from its section (bandwidth and delay are required)."""
    if not _require(problems, "torque_regulator", sec, ("bandwidth", "delay")):
        return None
    if sec.order == 1 and sec.damping is not None:
        problems.add(
            "[torque_regulator] damping",
            "is the damping of a second-order regulator: add order = 2, or remove it "
            "(a first-order lag Tr/(s+Tr) has none)",
            sec.damping,
        )
        return None
    damping = sec.damping if sec.damping is not None else DEFAULT_REGULATOR_DAMPING
    bandwidth, delay = _present(sec.bandwidth, sec.delay)
    return TorqueRegulator(
        bandwidth,
        delay,
        sec.pade_order,
        order=sec.order,
        damping=damping,
    )


_SPEED_KEYS = {"conventional": ("inner", "outer"), "work_torque": ("closed_loop", "feedforward")}


def _speed_regulator(
    problems: _Problems, sec: SpeedRegulatorSection, tr: TorqueRegulator | None
) -> SpeedRegulator | None:
    """SpeedRegulator; work-torque rates derive inner = 2 wc, outer = wc / 2."""
    if sec.type is None:
        problems.add("[speed_regulator] type", 'missing: expected "conventional" or "work_torque"')
        return None
    start = len(problems.lines)
    _refuse_other_type_keys(problems, sec)
    if sec.type == "conventional":
        rates = _conventional_rates(problems, sec)
    else:
        rates = _work_torque_rates(problems, sec, tr)
    if rates is None:
        return None
    inner, outer, closed, feed = rates
    if tr is not None:
        _check_inside_torque_loop(problems, sec, inner, tr.bandwidth)
    if len(problems.lines) != start:
        return None
    return SpeedRegulator(
        kind=sec.type,
        inner=inner,
        outer=outer,
        closed_loop=closed,
        feedforward=feed,
        other_rates=tuple(sec.other_rates),
        sample_time=sec.sample_time,
    )


def _refuse_other_type_keys(problems: _Problems, sec: SpeedRegulatorSection) -> None:
    """The rates of the other regulator type are refused, each by name."""
    other = "work_torque" if sec.type == "conventional" else "conventional"
    for key in _SPEED_KEYS[other]:
        if getattr(sec, key) is not None:
            problems.add(
                f"[speed_regulator] {key}",
                f'belongs to type = "{other}", not "{sec.type}"',
            )


_Rates = tuple[float, float, float | None, float | None]  # inner, outer, closed loop, feedforward


def _conventional_rates(problems: _Problems, sec: SpeedRegulatorSection) -> _Rates | None:
    """(inner, outer, None, None): both given, outer below inner."""
    if not _require(problems, "speed_regulator", sec, ("inner", "outer")):
        return None
    inner, outer = _present(sec.inner, sec.outer)
    if not outer < inner:
        problems.add(
            "[speed_regulator] outer",
            f"expected a rate below inner ({inner:.6g} rad/s), got {outer:.6g} rad/s",
        )
    return inner, outer, None, None


def _work_torque_rates(
    problems: _Problems, sec: SpeedRegulatorSection, tr: TorqueRegulator | None
) -> _Rates | None:
    """(2 wc, wc / 2, wc, feedforward): a feedforward between wc and the torque bandwidth."""
    if not _require(problems, "speed_regulator", sec, ("closed_loop",)):
        return None
    (closed,) = _present(sec.closed_loop)
    feed = sec.feedforward
    inner, outer = 2.0 * closed, closed / 2.0
    if feed is not None and not feed > closed:
        problems.add(
            "[speed_regulator] feedforward",
            f"expected a rate above closed_loop ({closed:.6g} rad/s), got {feed:.6g} rad/s",
        )
    if feed is not None and tr is not None and not feed < tr.bandwidth:
        problems.add(
            "[speed_regulator] feedforward",
            f"expected a rate below the torque regulator bandwidth "
            f"({tr.bandwidth:.6g} rad/s), got {feed:.6g} rad/s",
        )
    return inner, outer, closed, feed


def _check_inside_torque_loop(
    problems: _Problems, sec: SpeedRegulatorSection, inner: float, bandwidth: float
) -> None:
    """The inner speed loop, and each of ``other_rates``, below the torque regulator bandwidth."""
    if not inner < bandwidth:
        problems.add(
            "[speed_regulator] " + ("inner" if sec.type == "conventional" else "closed_loop"),
            f"expected an inner speed loop ({inner:.6g} rad/s) below the torque regulator "
            f"bandwidth ({bandwidth:.6g} rad/s)",
        )
    for i, (other_inner, _) in enumerate(sec.other_rates):
        if not other_inner < bandwidth:
            problems.add(
                f"[speed_regulator] other_rates[{i}]",
                f"expected an inner rate ({other_inner:.6g} rad/s) below the torque regulator "
                f"bandwidth ({bandwidth:.6g} rad/s)",
            )


def _given(sec: _Section) -> dict[str, Any]:
    """The keys of a section that were written, with their converted values."""
    return {k: getattr(sec, k) for k in sec.model_fields_set}


def _rec(
    problems: _Problems,
    sec: RecSection,
    mech: TwoInertia | None,
    tr: TorqueRegulator | None = None,
) -> RecSpec | None:
    """RecSpec from ``[rec]``: RecSpec's defaults for what is not written.

    The compensator's latency is checked against the torque path ``tr``:
    ``computation_delay`` at most one sample, ``design_delay`` no shorter
    than the budget it over-estimates (recgen.design.delay_budget).
    """
    values = _given(sec)
    spec = RecSpec(**values)
    start = len(problems.lines)
    if mech is not None and mech.resonance * spec.sample_time >= math.pi:
        problems.add(
            "[rec] sample_time",
            f"expected a sample time below pi / resonance = {math.pi / mech.resonance:.6g} s "
            f"(the resonance must be below the Nyquist rate), got {spec.sample_time:.6g} s",
        )
    if spec.computation_delay > spec.sample_time * (1.0 + 1e-12):
        problems.add(
            "[rec] computation_delay",
            f"expected at most one sample_time ({spec.sample_time:.6g} s), got "
            f"{spec.computation_delay:.6g} s: a compensator that takes longer than a sample "
            "to compute misses its own updates; shorten the computation or lengthen sample_time",
        )
    if tr is not None and spec.design_delay is not None:
        # the budget's total: torque path + computation + the hold's half sample
        total = tr.delay + spec.computation_delay + 0.5 * spec.sample_time
        if spec.design_delay < total * (1.0 - 1e-12):
            problems.add(
                "[rec] design_delay",
                f"expected at least the delay budget's total {total:.6g} s "
                f"(torque_regulator.delay {tr.delay:.6g} s + computation_delay "
                f"{spec.computation_delay:.6g} s + half of sample_time "
                f"{0.5 * spec.sample_time:.6g} s), got {spec.design_delay:.6g} s: design_delay "
                "over-estimates the delay (thesis 7.2), never under-estimates it; raise it to "
                f"{total * 1e3:.6g} ms or more, or leave it out",
            )
    if len(problems.lines) != start:
        return None
    return spec


def _chart(sec: ChartSection | None) -> ChartSpec:
    """ChartSpec from ``[chart]``: the keys written (the rest take the chart's defaults)."""
    return ChartSpec() if sec is None else ChartSpec(**_given(sec))


def _notch(
    problems: _Problems, sec: NotchSection, mech: TwoInertia | None, present: bool
) -> NotchSpec | None:
    """NotchSpec from ``[notch]``; presets fix the dampings, and w = 0.975 w0 if not given."""
    start = len(problems.lines)
    values = _given(sec)
    if sec.kind == "lag":
        return _lag(problems, sec, values, start)
    if "lag_frequency" in values:
        problems.add("[notch] lag_frequency", 'applies to kind = "lag" only')
    preset = sec.preset if present else "hard"
    if preset is not None:
        if not _apply_preset(problems, sec, values, preset, mech):
            return None
    else:
        _check_own_dampings(problems, sec, values, start)
    if len(problems.lines) != start:
        return None
    return _below_nyquist(problems, NotchSpec(**values))


def _lag(
    problems: _Problems, sec: NotchSection, values: dict[str, Any], start: int
) -> NotchSpec | None:
    """A first-order lag: its frequency given, none of the notch's keys."""
    for key in ("frequency", "preset", "numerator_damping", "denominator_damping"):
        if key in values:
            problems.add(f"[notch] {key}", 'applies to kind = "notch" only, not "lag"')
    if sec.lag_frequency is None:
        problems.add("[notch] lag_frequency", 'missing: expected a rate, e.g. "60 rad/s"')
    if len(problems.lines) != start:
        return None
    return NotchSpec(**values)


def _apply_preset(
    problems: _Problems,
    sec: NotchSection,
    values: dict[str, Any],
    preset: str,
    mech: TwoInertia | None,
) -> bool:
    """Put the preset's dampings (and 0.975 x the resonance) into ``values``; False: no resonance.

    Dampings written beside a preset are refused, each by name.
    """
    for key in ("numerator_damping", "denominator_damping"):
        if key in values:
            problems.add(
                f"[notch] {key}",
                f'preset = "{preset}" sets the dampings; give the preset or the dampings, not both',
            )
    zn, z0 = NOTCH_PRESETS[preset]
    values.update(numerator_damping=zn, denominator_damping=z0, preset=preset)
    if sec.frequency is None:
        if mech is None:
            return False
        values["frequency"] = PRESET_FREQUENCY_FACTOR * mech.resonance
    return True


def _check_own_dampings(
    problems: _Problems, sec: NotchSection, values: dict[str, Any], start: int
) -> None:
    """Without a preset: frequency and both dampings given, and zn < z0."""
    for key, desc in (
        ("frequency", 'a rate, e.g. "285 rad/s"'),
        ("numerator_damping", "a damping ratio in [0, 1), e.g. 0.0"),
        ("denominator_damping", "a damping ratio in (0, 1), e.g. 0.2"),
    ):
        if key not in values:
            problems.add(
                f"[notch] {key}", f'missing: expected {desc} (or preset = "hard" | "soft")'
            )
    if len(problems.lines) != start:
        return
    zn, z0 = _present(sec.numerator_damping, sec.denominator_damping)
    if not zn < z0:
        problems.add(
            "[notch] numerator_damping",
            f"expected a value below denominator_damping ({z0:g}), "
            f"got {zn:g}: a notch needs zn < z0",
        )


def _below_nyquist(problems: _Problems, spec: NotchSpec) -> NotchSpec | None:
    """The notch frequency below the Nyquist rate of its sample time."""
    if spec.frequency * spec.sample_time >= math.pi:
        problems.add(
            "[notch] sample_time",
            f"expected a sample time below pi / frequency = {math.pi / spec.frequency:.6g} s, "
            f"got {spec.sample_time:.6g} s",
        )
        return None
    return spec
