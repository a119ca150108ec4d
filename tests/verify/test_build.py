"""The cffi harness on hand-written C filters with the recgen API (no generator needed).

References are independent of the harness: scipy's ``freqz_zpk``/``sosfilt``
for the float biquad, a three-line numpy integer model for the q15 filter,
and the dead-band theory of a rounded first-order loop for its limit cycle.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from recgen import stimuli
from recgen.verify import checks
from recgen.verify.build import BuildError, FilterApi, compile_filters, find_compiler

TS = 1e-3
# Lab hard notch: w 285 rad/s, zn 0, z0 0.2, bilinear prewarped at w.
W, ZN, Z0 = 285.0, 0.0, 0.2


def _notch_sos() -> np.ndarray:
    """Discrete lab notch (prewarped bilinear) as one scipy SOS row."""
    z = np.roots([1.0, 2 * ZN * W, W * W])
    p = np.roots([1.0, 2 * Z0 * W, W * W])
    fs_warp = W / (2.0 * math.tan(W * TS / 2.0))  # bilinear 'fs' that maps W exactly
    zd, pd, kd = signal.bilinear_zpk(z, p, 1.0, fs_warp)
    return signal.zpk2sos(zd, pd, kd)


def _f64_sources(sos: np.ndarray) -> dict[str, str]:
    b0, b1, b2, _, a1, a2 = (float(v) for v in sos[0])
    h = """#ifndef TINY_F64_H
#define TINY_F64_H
#include <stddef.h>
#define TINY_F64_SAMPLE_TIME_S 0.001
#define TINY_F64_INPUT_FULL_SCALE_PU 2.0
#define TINY_F64_OUTPUT_FULL_SCALE_PU 2.0
#define TINY_F64_COEFF_CRC32 0x12345678u
typedef struct { double d1; double d2; } tiny_f64_state_t;
void tiny_f64_init(tiny_f64_state_t *s);
void tiny_f64_init_steady(tiny_f64_state_t *s, double x);
double tiny_f64_step(tiny_f64_state_t *s, double x);
void tiny_f64_process(tiny_f64_state_t *s, const double *x, double *y, size_t n);
#endif
"""
    c = f"""#include "tiny_f64.h"
static const double k[5] = {{ {b0!r}, {b1!r}, {b2!r}, {a1!r}, {a2!r} }};
void tiny_f64_init(tiny_f64_state_t *s) {{ s->d1 = 0.0; s->d2 = 0.0; }}
void tiny_f64_init_steady(tiny_f64_state_t *s, double x) {{
    double y = x * (k[0] + k[1] + k[2]) / (1.0 + k[3] + k[4]);
    s->d2 = k[2] * x - k[4] * y;
    s->d1 = k[1] * x - k[3] * y + s->d2;
}}
double tiny_f64_step(tiny_f64_state_t *s, double x) {{
    double y = k[0] * x + s->d1;
    s->d1 = k[1] * x - k[3] * y + s->d2;
    s->d2 = k[2] * x - k[4] * y;
    return y;
}}
void tiny_f64_process(tiny_f64_state_t *s, const double *x, double *y, size_t n) {{
    size_t i;
    for (i = 0; i < n; ++i) {{ y[i] = tiny_f64_step(s, x[i]); }}
}}
"""
    return {"tiny_f64.h": h, "tiny_f64.c": c}


# q15 first-order low pass y = round((B x + A y1) / 2^15), saturated to int16.
QB, QA = 6554, 26214

_Q15_H = """#ifndef TINY_Q15_H
#define TINY_Q15_H
#include <stddef.h>
#include <stdint.h>
#define TINY_Q15_SAMPLE_TIME_S 0.001
#define TINY_Q15_INPUT_FULL_SCALE_PU 2.0
#define TINY_Q15_OUTPUT_FULL_SCALE_PU 2.0
#define TINY_Q15_COEFF_CRC32 0x0u
typedef struct { int16_t y1; } tiny_q15_state_t;
void tiny_q15_init(tiny_q15_state_t *s);
void tiny_q15_init_steady(tiny_q15_state_t *s, int16_t x);
int16_t tiny_q15_step(tiny_q15_state_t *s, int16_t x);
void tiny_q15_process(tiny_q15_state_t *s, const int16_t *x, int16_t *y, size_t n);
#endif
"""

_Q15_C = f"""#include "tiny_q15.h"
static int16_t next(int16_t y1, int16_t x) {{
    int32_t acc = (int32_t){QB} * x + (int32_t){QA} * y1 + 16384;
    /* floor division by 2^15 without shifting a negative value */
    int32_t q = (acc >= 0) ? acc / 32768 : -((-acc + 32767) / 32768);
    if (q > 32767) {{ q = 32767; }}
    if (q < -32768) {{ q = -32768; }}
    return (int16_t)q;
}}
void tiny_q15_init(tiny_q15_state_t *s) {{ s->y1 = 0; }}
void tiny_q15_init_steady(tiny_q15_state_t *s, int16_t x) {{
    int i;
    s->y1 = 0;
    for (i = 0; i < 400; ++i) {{ s->y1 = next(s->y1, x); }}
}}
int16_t tiny_q15_step(tiny_q15_state_t *s, int16_t x) {{
    s->y1 = next(s->y1, x);
    return s->y1;
}}
void tiny_q15_process(tiny_q15_state_t *s, const int16_t *x, int16_t *y, size_t n) {{
    size_t i;
    for (i = 0; i < n; ++i) {{ y[i] = tiny_q15_step(s, x[i]); }}
}}
"""


def _q15_model(x: np.ndarray) -> np.ndarray:
    """Integer reference of the q15 filter (Python ints: exact)."""
    y1 = 0
    out = np.empty(x.size, dtype=np.int64)
    for i, xi in enumerate(x.astype(np.int64).tolist()):
        y1 = min(32767, max(-32768, (QB * xi + QA * y1 + 16384) >> 15))
        out[i] = y1
    return out


COMPILERS = ["gcc", "clang"]


@pytest.fixture(scope="session", params=COMPILERS)
def tiny_build(request, tmp_path_factory):
    """Both hand-written filters compiled once per compiler into one shared object."""
    cc = request.param
    if find_compiler(cc) is None:
        pytest.skip(f"{cc} not found: install {cc}")
    src = tmp_path_factory.mktemp(f"tiny_src_{cc}")
    for name, text in {
        **_f64_sources(_notch_sos()),
        "tiny_q15.h": _Q15_H,
        "tiny_q15.c": _Q15_C,
    }.items():
        (src / name).write_text(text)
    apis = [
        FilterApi("tiny_f64", "f64", "tiny_f64.h", "tiny_f64.c"),
        FilterApi("tiny_q15", "q15", "tiny_q15.h", "tiny_q15.c"),
    ]
    return compile_filters(src, apis, tmp_path_factory.mktemp(f"tiny_build_{cc}"), compiler=cc)


def test_probe_reads_defines_and_layout(tiny_build):
    """The probe (both headers in one file) reports sizes and #defines as written."""
    f = tiny_build.filters["tiny_f64"]
    assert (f.state_size, f.state_align) == (16, 8)
    assert f.sample_time_s == 0.001 and f.input_full_scale_pu == 2.0
    assert f.coeff_crc32 == 0x12345678
    q = tiny_build.filters["tiny_q15"]
    assert (q.state_size, q.state_align) == (2, 2)


def test_sine_fit_response_matches_scipy(tiny_build):
    """Sine fits of the compiled notch agree with scipy's H(e^jwT) to 1e-6 dB / 1e-5 deg."""
    f = tiny_build.filters["tiny_f64"]
    sos = _notch_sos()
    freqs = checks.fr_frequencies(TS, 50)
    r = float(np.max(np.abs(signal.sos2zpk(sos)[1])))
    settle = checks.settle_samples(r)
    measured = checks.sine_fit_response(f.run, freqs, TS, np.full(freqs.size, 1.5), settle)
    _, ref = signal.sosfreqz(sos, worN=freqs, fs=1.0 / TS)
    err = checks.fr_errors(measured, ref, freqs)
    assert err.points == 50
    assert err.max_db < 1e-6 and err.max_deg < 1e-5
    # the notch null itself: |H| at exactly W is ~0 in both
    assert abs(f.run(np.sin(W * TS * np.arange(settle + 4000)))[settle:]).max() < 1e-9


def test_f64_matches_sosfilt_and_steady(tiny_build):
    """f64 C equals scipy.sosfilt within 1e-12 pu; init_steady holds the output constant."""
    f = tiny_build.filters["tiny_f64"]
    x = 2.0 * stimuli.random(100_000)
    stats = checks.error_stats(f.run(x), signal.sosfilt(_notch_sos(), x), lsb=2.0 * 2.0**-52)
    assert stats.max_abs < 1e-12 and stats.samples == 100_000
    y0, dev = checks.steady_output(f.run(np.full(5000, 0.7), steady=0.7))
    assert y0 == pytest.approx(0.7, abs=1e-12)  # notch DC gain is exactly 1
    assert dev < 1e-14


def test_q15_bit_exact_against_integer_model(tiny_build):
    """The q15 filter equals its integer model over 1e5 random codes and full-scale steps."""
    q = tiny_build.filters["tiny_q15"]
    for kind in ("random", "steps"):
        x = stimuli.to_codes(stimuli.stimulus(kind, 100_000, TS), "q15")
        np.testing.assert_array_equal(q.run(x).astype(np.int64), _q15_model(x))


def test_limit_cycle_matches_deadband_theory(tiny_build):
    """After a full-scale impulse the q15 loop sticks at the dead band round(a y) = y: 2 LSB."""
    q = tiny_build.filters["tiny_q15"]
    x = np.zeros(3000, dtype=np.int16)
    x[0] = 32767
    y = stimuli.from_codes(q.run(x), "q15")
    lc = checks.limit_cycle(y, lsb=2.0**-15, settle=checks.settle_samples(QA / 2**15, 1e-6))
    a = QA / 2**15
    deadband = math.floor(0.5 / (1.0 - a))  # largest |y| with round(a y) == y
    assert lc.max_lsb == deadband == 2
    assert not lc.passed  # a 1 LSB bound is violated and reported


def test_strict_flags_reject_implicit_conversion(tmp_path):
    """-Wconversion -Werror is in force: an implicit double -> float narrowing fails the build."""
    h = _Q15_H.replace("tiny_q15", "bad").replace("TINY_Q15", "BAD")
    (tmp_path / "bad.h").write_text(h)
    c = _Q15_C.replace("tiny_q15", "bad").replace("return (int16_t)q;", "return q;")
    (tmp_path / "bad.c").write_text(c)
    with pytest.raises(BuildError, match="Wconversion"):
        compile_filters(tmp_path, [FilterApi("bad", "q15", "bad.h", "bad.c")], tmp_path / "b")
