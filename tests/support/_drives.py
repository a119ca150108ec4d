"""Plausible drive files for the property test, and the check every one must pass.

:func:`drive_toml` writes a drive file (per-unit form, two-inertia or a
three-mass chain) from a handful of parameters in the ranges issue 9 lists;
:func:`outcome` runs it the way ``recgen build`` does (load, design and vet,
quantise and emit every variant, compile and verify) and says how it ended:
``"pass"``, or ``"design: <reason>"`` for a design that cannot be realised.
A verification failure (a false alarm of the checks) raises AssertionError.
"""

from __future__ import annotations

import contextlib
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from unittest import mock

VARIANTS = ("f64", "f32", "q31", "q15")


@dataclass(frozen=True)
class DriveDraw:
    """The drawn parameters of one drive (SI-ish units as the config writes them)."""

    multimass: bool
    resonance_hz: float
    inertia_ratio: float  # J_load / J_motor
    total_inertia_s: float
    delay_ms: float
    torque_bandwidth: float  # rad/s
    rec_sample_ms: float
    notch_sample_ms: float
    dynamics: str  # "estimator" | "compensator"
    dc_block: bool
    rec_clamp: float  # pu (2.0 never reached in practice: "without")
    notch_clamp: float | None


def drive_toml(d: DriveDraw) -> str:
    """The drive file of a draw (per-unit mechanics; speed loops scaled to the resonance)."""
    w0 = 2.0 * math.pi * d.resonance_hz
    j1 = d.total_inertia_s / (1.0 + d.inertia_ratio)
    j2 = d.total_inertia_s - j1
    inner = min(20.0, w0 / 6.0, d.torque_bandwidth / 5.0)
    lines = [
        "[drive]",
        'name = "drawn"',
        "",
    ]
    if d.multimass:
        # motor -K1 (sensor)- pinion -K2 (stiff)- load; K1 from w0 on the motor/rest split
        jp = 0.1 * j2
        jl = j2 - jp
        k1 = w0 * w0 * j1 * j2 / (j1 + j2)
        lines += [
            "[[mechanics.inertia]]",
            'name = "motor"',
            f"inertia_pu = {j1!r}",
            "[[mechanics.inertia]]",
            'name = "pinion"',
            f"inertia_pu = {jp!r}",
            "[[mechanics.inertia]]",
            'name = "load"',
            f"inertia_pu = {jl!r}",
            "load_share = 1.0",
            "[[mechanics.spring]]",
            'between = ["motor", "pinion"]',
            f"stiffness_pu = {k1!r}",
            "sensor = true",
            "[[mechanics.spring]]",
            'between = ["pinion", "load"]',
            f"stiffness_pu = {8.0 * k1!r}",
        ]
    else:
        k = w0 * w0 * j1 * j2 / (j1 + j2)
        lines += [
            "[mechanics]",
            f"motor_inertia_pu = {j1!r}",
            f"load_inertia_pu = {j2!r}",
            f"stiffness_pu = {k!r}",
        ]
    lines += [
        "",
        "[torque_regulator]",
        f'bandwidth = "{d.torque_bandwidth!r} rad/s"',
        f'delay = "{d.delay_ms!r} ms"',
        "",
        "[speed_regulator]",
        'type = "conventional"',
        f'inner = "{inner!r} rad/s"',
        f'outer = "{inner / 2.0!r} rad/s"',
        "",
        "[rec]",
        f'sample_time = "{d.rec_sample_ms!r} ms"',
        f'dynamics = "{d.dynamics}"',
        f"output_clamp = {d.rec_clamp!r}",
    ]
    if d.dc_block:
        lines.append(f'dc_block = "{min(100.0, w0 / 3.0)!r} rad/s"')
    lines += [
        "",
        "[notch]",
        f'frequency = "{0.97 * w0!r} rad/s"',
        "numerator_damping = 0.05",
        "denominator_damping = 0.2",
        f'sample_time = "{d.notch_sample_ms!r} ms"',
    ]
    if d.notch_clamp is not None:
        lines.append(f"output_clamp = {d.notch_clamp!r}")
    return "\n".join(lines) + "\n"


#: The design's findings that never fail a design nor change a filter: the robustness sweep,
#: the chapter-7 margins and the control chart (recgen.design.design_drive stores them in
#: the Design record, beside its ``failures``). Over half of a drawn drive's design time.
FINDINGS = ("sweep_robustness", "chapter7_margins", "control_chart")


@contextlib.contextmanager
def _without_findings():
    """Inside: :data:`FINDINGS` return None in ``recgen.design``.

    The realised filters come from design_rec and design_notch, and a design reason
    from the Nyquist and loop vetting: neither reads a finding, so the outcome is the
    same as with the full design. A name that has moved fails here, loudly, so the
    drives do not silently go back to the slow path.
    """
    import recgen.design as design

    with contextlib.ExitStack() as stack:
        for name in FINDINGS:
            assert hasattr(design, name), f"recgen.design.{name} moved: update {__file__}"
            stack.enter_context(mock.patch.object(design, name, lambda *a, **k: None))
        yield


def outcome(path: Path, samples: int = 2000) -> str:
    """How ``recgen build`` of ``path`` ends: ``"pass"`` or ``"design: ..."``.

    As in ``recgen build`` (its design, emit and verify stages; not the vetting
    of what runs nor the time simulation), a design that fails its loop checks
    is still discretised, emitted and verified (the sheet says what failed), a
    variant that cannot be realised or proved free of overflow is a design
    reason, and every other variant is verified. A failed verification check
    raises AssertionError with its sentences.
    """
    from recgen.config import load_config
    from recgen.core.errors import DesignError
    from recgen.design import design_drive
    from recgen.pipeline import emit_variant, make_build
    from recgen.verify.run import verify_directory

    drive = load_config(path)
    try:
        with _without_findings():
            design = design_drive(drive)
        st = make_build(drive, VARIANTS, vet=False, design=design)
    except DesignError as exc:  # a filter that cannot be designed (a pole beyond Nyquist)
        return f"design: {exc}"
    emitted, refused = {}, []
    for v in VARIANTS:  # as recgen build: each variant that can be emitted is verified
        try:
            emitted[v] = emit_variant(st, v)
        except DesignError as exc:  # quantised pole off the unit circle, no overflow proof
            refused.append(f"generate {v}: {exc}")
    reasons = refused + list(design.failures)
    if not emitted:
        return "design: " + "; ".join(reasons)
    with tempfile.TemporaryDirectory(prefix="recgen-prop-") as tmp:
        for v, files in emitted.items():
            for name, text in files.items():
                p = Path(tmp) / v / name
                p.parent.mkdir(parents=True, exist_ok=True)
                p.write_text(text)
        report = verify_directory(tmp, compilers=("gcc",), samples=samples)
    bad = [msg for f in report["filters"] for msg in f["failures"]]
    assert report["passed"], "verification false alarm: " + " | ".join(bad)
    return "design: " + "; ".join(reasons) if reasons else "pass"
