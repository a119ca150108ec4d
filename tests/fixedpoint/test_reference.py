"""Number formats and the integer reference: independent per-sample models, CMSIS-DSP, scipy."""

from __future__ import annotations

import json
import struct
import zlib

import numpy as np
import pytest
from _arith_cases import ALL, lab_notch, lab_rec, notch
from _crc import table_crc
from scipy import signal

from recgen.core.errors import DesignError, InputError
from recgen.core.names import VARIANTS
from recgen.discrete import discretize, to_sos
from recgen.fixedpoint import (
    Implementation,
    implement,
    quantisation_report,
    simulate,
)


def _impl(name: str, variant: str) -> Implementation:
    return implement(to_sos(discretize(ALL[name]())), variant)


def _floor_div(a: int, q: int) -> int:
    return (a + (1 << (q - 1))) // (1 << q)  # Python ints: exact floor


def _python_int_model(impl: Implementation, x: list[int]) -> list[int]:
    """Scalar Python-int model written from the spec text in formats.py (no numpy).

    Feedback sections keep the residue ``e = acc - y 2**q`` and subtract
    ``floor((a1 e1 + a2 e2 + 2**(q-1)) / 2**q)``; the output residue adds
    ``floor((e G + 2**(q-1)) / 2**q)`` of the last section's residue; an
    input-residue section adds ``floor((b0 r + b1 r1 + b2 r2 + 2**(p-1)) / 2**p)``
    of the previous section's residues ``r`` (``p`` its fraction bits).
    """
    bits = impl.word_bits
    st = [[0] * 8 for _ in impl.sections]
    out = []
    for xv in x:
        v = xv * 65536 if impl.variant == "q15" else xv
        e = 0
        p = 31
        for s, sec in zip(st, impl.sections, strict=True):
            b0, b1, b2 = sec.b
            a1, a2 = sec.a
            acc = b0 * v + b1 * s[0] + b2 * s[1] - a1 * s[2] - a2 * s[3]
            r = e if sec.input_residue else 0
            if sec.input_residue:
                acc += _floor_div(b0 * r + b1 * s[6] + b2 * s[7], p)
            if sec.feedback:
                acc -= _floor_div(a1 * s[4] + a2 * s[5], sec.q)
            assert abs(acc) + 2 ** (sec.q - 1) < 2**63
            yu = _floor_div(acc, sec.q)
            e = acc - yu * 2**sec.q
            assert -(2 ** (sec.q - 1)) <= e < 2 ** (sec.q - 1)
            y = min(max(yu, -(2**31)), 2**31 - 1)
            s[:] = [v, s[0], y, s[2], e if sec.feedback else 0, s[4], r, s[6]]
            v = y
            p = sec.q
        p = v * impl.output_gain
        if impl.output_residue:
            p += _floor_div(e * impl.output_gain, impl.sections[-1].q)
        o = _floor_div(p, impl.output_q)
        o = min(max(o, -(2 ** (bits - 1))), 2 ** (bits - 1) - 1)
        if impl.clamp_word is not None:
            o = min(max(o, -impl.clamp_word), impl.clamp_word)
        out.append(o)
    return out


@pytest.mark.parametrize("variant", ["q31", "q15"])
@pytest.mark.parametrize("name", sorted(ALL))
def test_numpy_model_equals_python_int_model(name, variant):
    """Vectorised int64 model == arbitrary-precision scalar model, random and full-scale input."""
    impl = _impl(name, variant)
    rng = np.random.default_rng(11)
    top = 2 ** (impl.word_bits - 1)
    x = rng.integers(-top, top, size=(3, 600))
    x[1, 100:300] = top - 1
    x[1, 300:] = -top
    x = x.astype(np.int16 if variant == "q15" else np.int32)
    y = simulate(impl, x)
    for row in range(3):
        assert y[row].tolist() == _python_int_model(impl, x[row].tolist())


@pytest.mark.parametrize("variant", ["f64", "f32"])
def test_float_model_matches_scipy(variant):
    """DF2T model vs scipy sosfilt of the stored coefficients: 1e-13 (f64) / 1e-5 (f32) pu."""
    impl = _impl("lab_rec", variant)
    x = np.random.default_rng(2).uniform(-1, 1, 4000)
    y = simulate(impl, impl.to_word(x))
    ref = signal.sosfilt(impl.quantised_sos(), x.astype(np.float32 if variant == "f32" else float))
    ref = np.clip(ref, -0.67, 0.67)
    tol = 1e-13 if variant == "f64" else 1e-5
    assert np.max(np.abs(y - ref)) < tol


def test_q15_lab_notch_beats_cmsis_by_20_db():
    """Error vs float64 design: ours near the 0.289 LSB rounding floor; CMSIS q15 about 7 LSB."""
    dsp = pytest.importorskip("cmsisdsp", reason="cmsisdsp not installed: pip install cmsisdsp")
    cascade = to_sos(discretize(lab_notch()))
    impl = implement(cascade, "q15")
    x = impl.to_word(np.random.default_rng(5).uniform(-1.0, 1.0, 100_000))
    ref = signal.sosfilt(cascade.pu_sos(), impl.input_from_word(x)) * impl.output_scale
    ours = np.sqrt(np.mean((simulate(impl, x) - ref) ** 2))
    row = cascade.pu_sos()[0]  # IFS == OFS: the same filter in words
    post = 1
    coef = np.array([row[0], 0.0, row[1], row[2], -row[4], -row[5]])
    inst = dsp.arm_biquad_casd_df1_inst_q15()
    dsp.arm_biquad_cascade_df1_init_q15(
        inst, 1, np.round(coef * 2 ** (15 - post)).astype(np.int16), np.zeros(4, np.int16), post
    )
    theirs = np.sqrt(np.mean((dsp.arm_biquad_cascade_df1_q15(inst, x) - ref) ** 2))
    print(f"q15 lab notch RMS error: recgen {ours:.4f} LSB, CMSIS {theirs:.3f} LSB")
    assert ours == pytest.approx(1 / np.sqrt(12), rel=0.03)  # output rounding floor
    assert 20 * np.log10(theirs / ours) >= 20.0


@pytest.mark.parametrize("variant", ["q31", "q15"])
def test_init_steady_is_an_exact_fixed_point(variant):
    """Constant input after init_steady: every output equal, and equal to the DC gain x."""
    impl = _impl("lab_rec", variant)
    x0 = impl.to_word(np.array([0.3]))[0]
    y = simulate(impl, np.full(500, x0), steady=x0)
    assert np.ptp(y) == 0
    assert impl.from_word(y[0]) == pytest.approx(-0.51 * 0.3, abs=2 * impl.lsb_pu)


def test_init_steady_float_constant_to_rounding():
    """f32: output stays at the stored filter's DC gain x 0.7 (scipy) within float32 round-off."""
    impl = _impl("lab_notch", "f32")
    y = simulate(impl, np.full(200, 0.7, np.float32), steady=np.float32(0.7))
    _, h0 = signal.sosfreqz(impl.quantised_sos(), [0.0])
    ulp = np.spacing(np.float32(0.7))
    assert np.max(np.abs(y - 0.7 * h0[0].real)) < 32 * ulp  # DF2T round-off, noise gain ~12
    assert np.ptp(y) < 16 * ulp


@pytest.mark.parametrize("variant", VARIANTS)
def test_json_round_trip_and_crc(variant):
    """to_dict/from_dict through JSON text is lossless; crc32 is zlib over the packed table."""
    impl = _impl("mill_rec", variant)
    text = json.dumps(impl.to_dict(), sort_keys=True)
    # the prewarp is the manifest entry's (prewarp_rad_s), not the dict's
    back = Implementation.from_dict(json.loads(text), impl.prewarp)
    assert back == impl and back.io == impl.io
    fmt = {"f64": "d", "f32": "f"}.get(variant, "i")
    words = impl.coefficient_words()
    assert impl.crc32 == table_crc(variant, words)
    assert impl.crc32 != zlib.crc32(struct.pack(f"<{len(words)}{fmt}", *words))  # + header
    assert len(impl.coefficient_table()) == len(words)


def test_quantised_response_close_to_design():
    """q31 coefficient quantisation moves the notch response by < 1e-5 dB off the notch."""
    impl = _impl("lab_notch", "q31")
    wt = np.linspace(0.05, 3.0, 400)
    wt = wt[np.abs(wt - 0.285) > 0.02]
    _, hq = signal.sosfreqz(impl.quantised_sos(), wt)
    _, hd = signal.sosfreqz(impl.design_sos(), wt)
    assert np.max(np.abs(20 * np.log10(np.abs(hq) / np.abs(hd)))) < 1e-5
    rep = quantisation_report(impl)
    assert rep.ok and rep.max_pole_radius < 1.0
    poles = [r for r in rep.rows if r.kind == "pole"]
    # designed poles: scipy's bilinear_zpk prewarped at 285 rad/s; damping and frequency of
    # s = ln(z) / T (0.1974 and 285.15 rad/s: prewarping moves z0 = 0.2 by 1.3 %)
    w = 285.0
    fs = w / (2 * np.tan(w * 1e-3 / 2))
    _, pd, _ = signal.bilinear_zpk([1j * w, -1j * w], np.roots([1, 2 * 0.2 * w, w * w]), 1, fs)
    sd = np.log(pd[np.argmax(pd.imag)]) / 1e-3
    for r in poles:
        assert r.designed_radius == pytest.approx(abs(pd[0]), rel=1e-12)
        assert r.designed_damping == pytest.approx(-sd.real / abs(sd), rel=1e-9)
        assert r.designed_frequency == pytest.approx(abs(sd), rel=1e-9)
        assert abs(r.quantised_damping - r.designed_damping) < 1e-6
    assert poles[0].designed_damping == pytest.approx(0.2, rel=0.02)


def test_quantised_pole_leaving_unit_circle_is_design_error():
    """z0 = 1e-9: radius 1 - 2.85e-10 quantises onto the circle in Q2.29 (exit 1); f64 copes."""
    cascade = to_sos(discretize(notch(285.0, 0.0, 1e-9)))
    with pytest.raises(DesignError, match="unit circle") as exc:
        implement(cascade, "q31")
    assert exc.value.exit_code == 1
    implement(cascade, "f64")


def test_bad_variant_and_full_scale_are_input_errors():
    cascade = to_sos(discretize(lab_rec()))
    with pytest.raises(InputError, match="variant"):
        implement(cascade, "q7")
    with pytest.raises(InputError, match="input_full_scale"):
        implement(cascade, "q15", input_full_scale=-1.0)
