"""Accuracy of the fixed-point kernels against float64 and CMSIS-DSP (PyPI ``cmsisdsp``, host).

The error is measured against scipy ``sosfilt`` of the unquantised design on
fixed-seed white noise scaled so the float64 output peaks at 90 % of full
scale (linear range for every implementation). CMSIS-DSP gets the same
sections, the output gain folded into the last one, quantised by its own
rules (q31/q15 words with the smallest postShift).
"""

from __future__ import annotations

import numpy as np
import pytest
from _arith_cases import ALL, REAL
from scipy import signal

from recgen.discrete import discretize, to_sos
from recgen.fixedpoint import Implementation, implement, simulate
from recgen.fixedpoint.wordopt import response_error

FLOOR = 1.0 / np.sqrt(12.0)  # RMS of one uniform rounding, in LSB


def _dsp():
    return pytest.importorskip("cmsisdsp", reason="cmsisdsp not installed: pip install cmsisdsp")


def _input(impl: Implementation, n: int = 40_000) -> np.ndarray:
    u = np.random.default_rng(5).uniform(-1.0, 1.0, n) * impl.input_full_scale
    peak = np.max(np.abs(signal.sosfilt(impl.design_sos(), u)))
    return impl.to_word(u * min(1.0, 0.9 * impl.output_full_scale / peak))


def _rms_lsb(impl: Implementation, x: np.ndarray, y: np.ndarray, sos=None) -> float:
    sos = impl.design_sos() if sos is None else sos
    ref = signal.sosfilt(sos, impl.input_from_word(x)) * impl.output_scale
    return float(np.sqrt(np.mean((np.asarray(y, float) - ref) ** 2)))


def _cmsis(impl: Implementation, x: np.ndarray, kind: str) -> np.ndarray:
    """Run CMSIS-DSP ``kind`` (df1_q15, df1_q31, 32x64) on impl's design, interface words."""
    dsp = _dsp()
    rows = np.array([[*s.design_b, 1.0, *s.design_a] for s in impl.sections])
    rows[-1, :3] *= impl.design_output_gain
    coeffs = np.hstack([rows[:, :3], -rows[:, 4:]])
    post = max(0, int(np.ceil(np.log2(np.max(np.abs(coeffs)) * (1 + 2**-14)))))
    n = len(rows)
    if kind == "df1_q15":
        c = np.clip(np.round(coeffs / 2.0**post * 2**15), -(2**15), 2**15 - 1).astype(np.int16)
        c = np.column_stack([c[:, 0], np.zeros(n, np.int16), c[:, 1:]]).ravel()
        st = dsp.arm_biquad_casd_df1_inst_q15()
        dsp.arm_biquad_cascade_df1_init_q15(st, n, c, np.zeros(4 * n, np.int16), post)
        return dsp.arm_biquad_cascade_df1_q15(st, x)
    c = np.clip(np.round(coeffs / 2.0**post * 2**31), -(2**31), 2**31 - 1).astype(np.int32)
    c = c.ravel()
    if kind == "df1_q31":
        st = dsp.arm_biquad_casd_df1_inst_q31()
        dsp.arm_biquad_cascade_df1_init_q31(st, n, c, np.zeros(4 * n, np.int32), post)
        return dsp.arm_biquad_cascade_df1_q31(st, x)
    st = dsp.arm_biquad_cas_df1_32x64_ins_q31()
    dsp.arm_biquad_cas_df1_32x64_init_q31(st, n, c, np.zeros(4 * n, np.int64), post)
    return dsp.arm_biquad_cas_df1_32x64_q31(st, x)


def _impl(name: str, variant: str) -> Implementation:
    return implement(to_sos(discretize({**ALL, **REAL}[name]())), variant, output_clamp=None)


@pytest.mark.parametrize("name", sorted(ALL) + sorted(REAL))
def test_q31_no_worse_than_cmsis_df1_and_at_least_as_good_as_32x64(name):
    """recgen q31 <= arm_biquad_cascade_df1_q31 and <= arm_biquad_cas_df1_32x64_q31 (RMS)."""
    impl = _impl(name, "q31")
    x = _input(impl)
    ours = _rms_lsb(impl, x, simulate(impl, x))
    df1 = _rms_lsb(impl, x, _cmsis(impl, x, "df1_q31"))
    wide = _rms_lsb(impl, x, _cmsis(impl, x, "32x64"))
    print(
        f"q31 {name}: recgen {ours:.3f} LSB, CMSIS df1_q31 {df1:.3f}, 32x64 {wide:.3f} "
        f"({20 * np.log10(wide / ours):+.1f} dB vs 32x64)"
    )
    assert ours <= df1
    assert ours <= wide


@pytest.mark.parametrize("name", ["lab_notch", "mill_notch", "lab_rec", "mill_rec", "lab15_rec"])
def test_q31_arithmetic_noise_at_output_rounding_floor(name):
    """Against float64 of the *stored* words: residue feedback and carrying leave 1/sqrt(12) LSB."""
    impl = _impl(name, "q31")
    assert all(sec.feedback for sec in impl.sections) and impl.output_residue
    assert all(sec.input_residue for sec in impl.sections[1:])
    x = _input(impl)
    noise = _rms_lsb(impl, x, simulate(impl, x), impl.quantised_sos())
    print(f"q31 {name}: arithmetic noise {noise:.4f} LSB (floor {FLOOR:.4f})")
    assert noise == pytest.approx(FLOOR, rel=0.03)


def test_lab15_rec_q31_at_output_rounding_floor_against_float64():
    """The real lab REC: 0.290 LSB RMS against the float64 design (5.7 before residue carrying).

    What is left above the 0.289 floor is coefficient quantisation (0.04 LSB,
    float64 of the stored words against the design); CMSIS-DSP's q31 biquads
    are about 11 LSB off on the same sections.
    """
    impl = _impl("lab15_rec", "q31")
    x = _input(impl)
    ours = _rms_lsb(impl, x, simulate(impl, x))
    u = impl.input_from_word(x)
    coef = (
        np.sqrt(
            np.mean(
                (signal.sosfilt(impl.quantised_sos(), u) - signal.sosfilt(impl.design_sos(), u))
                ** 2
            )
        )
        * impl.output_scale
    )
    print(f"q31 lab15_rec: {ours:.4f} LSB vs float64 (coefficients alone {coef:.4f})")
    assert ours == pytest.approx(np.hypot(FLOOR, coef), rel=0.03)
    assert coef < 0.1 and ours < 1.05 * FLOOR


@pytest.mark.parametrize("name", ["lab_notch", "mill_notch"])
def test_q15_notch_beats_cmsis_q15_by_20_db(name):
    """q15 at the 0.289 LSB floor; CMSIS q15 about 7 (lab) and 43 (mill) LSB."""
    impl = _impl(name, "q15")
    x = _input(impl)
    ours = _rms_lsb(impl, x, simulate(impl, x))
    theirs = _rms_lsb(impl, x, _cmsis(impl, x, "df1_q15"))
    print(f"q15 {name}: recgen {ours:.4f} LSB, CMSIS df1_q15 {theirs:.3f} LSB")
    assert ours == pytest.approx(FLOOR, rel=0.03)
    assert 20 * np.log10(theirs / ours) >= 20.0


@pytest.mark.parametrize("name", sorted(ALL) + sorted(REAL))
def test_optimised_words_respond_closer_than_rounding(name):
    """||h_q - h_design||_2 of the stored words <= that of independently rounded words."""
    impl = _impl(name, "q31")
    rows = np.array([[*s.design_b, 1.0, *s.design_a] for s in impl.sections])
    shifts = [s.shift for s in impl.sections]
    sg = impl.output_shift
    n = 20_000
    delta = np.zeros(n)
    delta[0] = 1.0
    h = signal.sosfilt(rows, delta) * impl.design_output_gain
    scales = [2.0 ** (31 - s) for s in shifts]
    rounded = [np.round(np.r_[r[:3], r[4:]] * c) for r, c in zip(rows, scales, strict=True)]
    g_round = float(np.round(impl.design_output_gain * 2.0 ** (31 - sg)))
    stored = [np.array([*s.b, *s.a], float) for s in impl.sections]
    ours = response_error(stored, shifts, float(impl.output_gain), sg, h)
    plain = response_error(rounded, shifts, g_round, sg, h)
    print(f"{name}: response error {ours:.3e} (rounding {plain:.3e})")
    assert ours <= plain
    for sec, r in zip(impl.sections, rounded, strict=True):
        if r[0] == r[2]:  # zeros on the unit circle stay on it
            assert sec.b[0] == sec.b[2]


@pytest.mark.parametrize("name", ["lab_notch", "mill_notch", "mill_rec"])
@pytest.mark.parametrize("frac", [0.41, -0.73, 0.002])
def test_init_steady_exact_with_residue_feedback(name, frac):
    """Feedback sections: init_steady is an exact fixed point, output equals DC gain x input."""
    impl = _impl(name, "q31")
    assert any(sec.feedback for sec in impl.sections)
    x0 = impl.to_word(np.array([frac * impl.input_full_scale]))[0]
    y = simulate(impl, np.full(400, x0), steady=x0)
    assert np.ptp(y) == 0
    _, h0 = signal.sosfreqz(impl.quantised_sos(), [0.0])
    expect = h0[0].real * impl.input_from_word(np.array([x0]))[0] * impl.output_scale
    assert abs(y[0] - expect) <= 1.0


def test_zero_input_settles_to_zero_with_feedback():
    """After a full-scale impulse the q31 notch returns to exactly 0 (no limit cycle)."""
    impl = _impl("mill_notch", "q31")
    x = np.zeros(20_000, np.int32)
    x[0] = 2**31 - 1
    y = simulate(impl, x)
    assert np.all(y[-5000:] == 0)


def test_old_dict_without_feedback_fields_loads():
    """Implementation dicts from before residue feedback load with feedback off."""
    impl = _impl("mill_rec", "q31")
    d = impl.to_dict()
    d.pop("output_residue")
    for s in d["sections"]:
        s.pop("feedback")
        s.pop("input_residue")
    old = Implementation.from_dict(d)
    assert not old.output_residue and not any(s.feedback for s in old.sections)
    assert not any(s.input_residue for s in old.sections)
    assert old.coefficient_words() == impl.coefficient_words()


def test_input_residue_without_feedback_is_refused():
    """A manifest with input_residue but no feedback upstream: InputError naming the field."""
    from recgen.core.errors import InputError

    d = _impl("mill_rec", "q31").to_dict()
    assert d["sections"][1]["input_residue"] is True
    d["sections"][0]["feedback"] = False
    with pytest.raises(InputError, match="input_residue"):
        Implementation.from_dict(d)
    d = _impl("mill_rec", "q31").to_dict()
    d["sections"][1]["feedback"] = False
    d["output_residue"] = False
    with pytest.raises(InputError, match="input_residue"):
        Implementation.from_dict(d)
