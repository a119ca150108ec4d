"""CMSIS-DSP variants (recgen.cmsis): layout and sign, the exact model, the proof, the folder.

The model of CMSIS's arithmetic (recgen.cmsis.arith) is checked word for word
against the PyPI ``cmsisdsp`` wheel's integer kernels on the host, and the
generated wrapper C with CMSIS-DSP's own C sources (the cmsisdsp sdist) on
emulated Cortex-M4F, M7 and M0+ for all three kernels. The wheel's float32 kernel is
built with ``-ffast-math`` (reassociated sums), so on the host float32 agrees
to a tolerance only; on the core, built without contraction, word for word.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess

import numpy as np
import pytest
from scipy import signal

from recgen.cmsis import arith, emit_cmsis_variant, realise
from recgen.cmsis.accuracy import error_figures
from recgen.cmsis.emit import render_cmsis
from recgen.core.names import CMSIS_VARIANTS

pytestmark = pytest.mark.xdist_group("cmsis")


@pytest.fixture(scope="module")
def lab():
    """The lab drive's filters, unvetted (the cascades every CMSIS variant starts from)."""
    from recgen.config import load_config
    from recgen.io.resources import example_config
    from recgen.pipeline import make_build

    return make_build(load_config(example_config("lab_15hp")), ("f32", "q31", "q15"), vet=False)


@pytest.fixture(scope="module")
def realised(lab):
    return {
        (fr.role, v): realise(fr.cascade, v, fr.prefix)
        for fr in lab.filters
        for v in CMSIS_VARIANTS
    }


def _inputs(cf, n=3000, seed=7):
    """Full-scale white noise and a full-scale square wave in the kernel's input type."""
    rng = np.random.default_rng(seed)
    bits = cf.kernel.bits
    if bits == 0:
        u = rng.uniform(-1.0, 1.0, n) * cf.input_scale
        sq = np.where((np.arange(n) // 97) % 2 == 0, 1.0, -1.0) * cf.input_scale
        return [u.astype(np.float32), sq.astype(np.float32)]
    dt = np.int32 if bits == 32 else np.int16
    lo, hi = -(2 ** (bits - 1)), 2 ** (bits - 1)
    sq = np.where((np.arange(n) // 97) % 2 == 0, hi - 1, lo)
    return [rng.integers(lo, hi, n).astype(dt), sq.astype(dt)]


def test_coefficients_in_cmsis_order_and_sign(lab, realised):
    """Each stage's words are b0 b1 b2 -a1 -a2 of scipy's sections of the discrete zpk."""
    for fr in lab.filters:
        df = fr.discrete
        sos = signal.zpk2sos(df.zeros, df.poles, df.gain, pairing="keep_odd")
        for v in CMSIS_VARIANTS:
            cf = realised[(fr.role, v)]
            real = cf.real_sos()
            assert cf.num_stages == len(sos)
            ours = sorted(tuple(np.round(r[4:], 3)) for r in real)
            theirs = sorted(tuple(np.round(r[4:], 3)) for r in sos)
            assert ours == theirs  # a1 a2 of every stage, the design's denominator
            w = np.asarray(cf.coefficients, dtype=float).reshape(cf.num_stages, -1)
            if cf.kernel.stage_words == 6:  # q15: b0 0 b1 b2 a1 a2
                assert np.all(w[:, 1] == 0)
                w = np.delete(w, 1, axis=1)
            scale = 2.0 ** (cf.post_shift - cf.kernel.bits + 1) if cf.kernel.bits else 1.0
            np.testing.assert_allclose(-w[:, 3:] * scale, real[:, 4:], rtol=0, atol=1e-12)
            # the whole cascade's pu gain: its DC gain equals the design's (fixed: times scales)
            dc = np.prod([r[:3].sum() / r[3:].sum() for r in real])
            dc_design = np.prod([r[:3].sum() / r[3:].sum() for r in sos])
            want = dc_design * (1.0 if not cf.kernel.bits else cf.input_scale / cf.output_scale)
            tol = 2e-3 if cf.kernel.bits == 16 else 1e-5
            assert dc == pytest.approx(want, rel=tol)


def test_post_shift_is_the_smallest_that_fits(realised):
    for cf in realised.values():
        if not cf.kernel.bits:
            assert cf.post_shift == 0
            continue
        real = np.abs(cf.real_sos()[:, [0, 1, 2, 4, 5]])
        top = 2.0 ** (cf.kernel.bits - 1)
        assert np.max(real) * 2.0**-cf.post_shift < 1.0
        assert cf.post_shift == 0 or np.max(real) * 2.0 ** -(cf.post_shift - 1) > (top - 1) / top


@pytest.mark.skipif(importlib.util.find_spec("cmsisdsp") is None, reason="cmsisdsp not installed")
@pytest.mark.parametrize("variant", ["cmsis_q31", "cmsis_q15"])
def test_model_equals_the_wheel_word_for_word(realised, variant):
    import cmsisdsp as dsp

    for role in ("rec", "notch"):
        cf = realised[(role, variant)]
        n = cf.num_stages
        coeffs = np.asarray(cf.coefficients)
        for x in _inputs(cf):
            if variant == "cmsis_q31":
                st = dsp.arm_biquad_casd_df1_inst_q31()
                dsp.arm_biquad_cascade_df1_init_q31(
                    st, n, coeffs.astype(np.int32), np.zeros(4 * n, np.int32), cf.post_shift
                )
                y = np.asarray(dsp.arm_biquad_cascade_df1_q31(st, x)).astype(np.int32)
            else:
                st = dsp.arm_biquad_casd_df1_inst_q15()
                dsp.arm_biquad_cascade_df1_init_q15(
                    st, n, coeffs.astype(np.int16), np.zeros(4 * n, np.int16), cf.post_shift
                )
                y = np.asarray(dsp.arm_biquad_cascade_df1_q15(st, x)).astype(np.int16)
            model = arith.run(cf.kernel.function, coeffs, cf.post_shift, x)
            assert np.array_equal(model, y), f"{role} {variant}"


@pytest.mark.skipif(importlib.util.find_spec("cmsisdsp") is None, reason="cmsisdsp not installed")
def test_float32_model_near_the_fast_math_wheel(realised):
    """The wheel reassociates (-ffast-math): equal to float32 rounding, not word for word."""
    import cmsisdsp as dsp

    for role in ("rec", "notch"):
        cf = realised[(role, "cmsis_f32")]
        n = cf.num_stages
        x = _inputs(cf)[0]
        st = dsp.arm_biquad_casd_df1_inst_f32()
        coeffs = np.asarray(cf.coefficients, np.float32)
        dsp.arm_biquad_cascade_df1_init_f32(st, n, coeffs, np.zeros(4 * n, np.float32))
        y = np.asarray(dsp.arm_biquad_cascade_df1_f32(st, x)).astype(np.float64)
        model = arith.run_f32(coeffs, x).astype(np.float64)
        exact = signal.sosfilt(cf.real_sos(), x.astype(np.float64))
        # both are float32 evaluations of the same stored filter: each within its own rounding
        # error of the exact output, so their gap is at most twice the model's
        gap = np.max(np.abs(model - exact))
        assert 0 < gap < 1e-4 * np.max(np.abs(exact))
        assert np.max(np.abs(y - model)) <= 2.0 * gap


def test_q31_output_wraps_and_q15_saturates_as_cmsis_does():
    """One stage b0 = 0.75 (postShift 1: gain 1.5) on a full-scale step, by hand."""
    x31 = np.full(3, 2**31 - 1, np.int32)
    y31 = arith.run_q31(np.array([3 * 2**29, 0, 0, 0, 0]), 1, x31)
    want = ((3 * 2**29 * (2**31 - 1)) >> 30) & 0xFFFFFFFF  # 1.5 * full scale, low 32 bits
    assert int(y31[0]) == want - 2**32  # wrapped negative
    y15 = arith.run_q15(np.array([3 * 2**13, 0, 0, 0, 0, 0]), 1, np.full(3, 32767, np.int16))
    assert np.all(y15 == 32767)
    # floor, not rounding: -1 * 0.5 -> -1 in q31 words
    assert arith.run_q31(np.array([2**30, 0, 0, 0, 0]), 0, np.array([-1], np.int32))[0] == -1


def test_proof_bounds_the_worst_case_input(realised):
    """The worst-case input of each stage (signs of its impulse response) stays inside the
    proof's bound and reaches its signal part to within the truncation term."""
    for (role, v), cf in realised.items():
        if not cf.kernel.bits:
            assert cf.proof == () and cf.headroom_bits is None
            continue
        assert cf.headroom_bits > 0
        top = 2 ** (cf.kernel.bits - 1)
        real = cf.real_sos()
        for p in cf.proof:
            k = p["stage"]
            h = signal.sosfilt(real[: k + 1], np.r_[1.0, np.zeros(4095)])
            x = np.where(h[::-1] >= 0, top - 1, -top).astype(np.int64)  # ends at the peak
            coeffs = np.asarray(cf.coefficients).reshape(cf.num_stages, -1)[: k + 1]
            y = arith.run(cf.kernel.function, coeffs.ravel(), cf.post_shift, x)
            peak = abs(int(y[-1]))
            assert peak <= p["output_bound"] <= p["output_limit"], (role, v, k)
            assert peak >= 0.999 * np.sum(np.abs(h)) * (top - 1), (role, v, k)
            assert p["acc_bound"] < 2.0**63


def test_errors_beside_recgen(lab, realised):
    """The sheet's figures: CMSIS's error recomputed here from the wheel-equal model."""
    own = {"cmsis_q31": "q31", "cmsis_q15": "q15", "cmsis_f32": "f32"}
    for fr in lab.filters:
        for v in ("cmsis_q15", "cmsis_f32"):
            cf = realised[(fr.role, v)]
            impl = fr.implementations[own[v]]
            e = error_figures(cf, impl, n=3000)
            # CMSIS q15 computes in int16 words at output_scale: at least the 1/sqrt(12) LSB of
            # its own words, in recgen's LSB
            if cf.kernel.bits:
                assert e.cmsis_rms_lsb >= 0.9 * 2**cf.output_shift / np.sqrt(12.0)
                assert e.recgen_rms_lsb < 1.0
            assert e.cmsis_rms_lsb > e.recgen_rms_lsb


def test_folder_manifest_and_c(lab, tmp_path):
    from recgen import __version__

    jsonschema = pytest.importorskip("jsonschema")
    from recgen.manifest import JSON_SCHEMA, manifest_problem

    files = emit_cmsis_variant(lab, "cmsis_q15", __version__)
    assert sorted(files) == [
        "lab_15hp_notch_cmsis_q15.c", "lab_15hp_notch_cmsis_q15.h", "lab_15hp_rec_cmsis_q15.c",
        "lab_15hp_rec_cmsis_q15.h", "manifest.json",
    ]  # fmt: skip
    m = json.loads(files["manifest.json"])
    jsonschema.Draft202012Validator(JSON_SCHEMA).validate(m)
    rec = m["filters"][0]["cmsis"]
    assert rec["kernel"] == "arm_biquad_cascade_df1_q15"
    assert len(rec["coefficients"]) == 6 * rec["num_stages"]
    assert emit_cmsis_variant(lab, "cmsis_q15", __version__) == files  # deterministic
    assert "CMSIS-DSP coefficient folder" in manifest_problem(tmp_path, m)
    words = ", ".join(str(w) for w in rec["coefficients"][:6])
    assert words in files["lab_15hp_rec_cmsis_q15.c"]


@pytest.fixture(scope="module")
def sources(tmp_path_factory):
    from recgen.cortexm.cmsis import find_sdist
    from recgen.cortexm.cmsis_variants import extract_kernels

    sdist = find_sdist()
    if sdist is None:
        pytest.skip("no cmsisdsp sdist (see .ci/run: pip download cmsisdsp --no-binary)")
    return extract_kernels(sdist, tmp_path_factory.mktemp("cmsis_src"))


def _write(realised, folder, variants=CMSIS_VARIANTS):
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for (_, v), cf in realised.items():
        if v in variants:
            for name, text in render_cmsis(cf, "0", "0" * 64).items():
                (folder / name).write_text(text)
                if name.endswith(".c"):
                    out.append(folder / name)
    return out


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")
def test_generated_c_is_warning_free_on_the_host(realised, sources, tmp_path):
    from recgen.verify.build import STRICT_FLAGS

    for src in _write(realised, tmp_path):
        # CMSIS-DSP's own headers as system headers: the generated file is what must be clean
        inc = [f"-isystem{sources / d}" for d in ("Include", "PrivateInclude")]
        cmd = [
            "gcc",
            *STRICT_FLAGS,
            "-O2",
            *inc,
            f"-I{tmp_path}",
            "-c",
            str(src),
            "-o",
            "/dev/null",
        ]
        done = subprocess.run(cmd, capture_output=True, text=True)
        assert done.returncode == 0, done.stderr


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None, reason="no arm-none-eabi-gcc")
def test_helium_is_refused_with_a_sentence(realised, sources, tmp_path):
    src = _write(realised, tmp_path, ("cmsis_q31",))[0]
    cmd = ["arm-none-eabi-gcc", "-mcpu=cortex-m55", "-mthumb", "-mfloat-abi=hard", "-O2",
           f"-I{sources / 'Include'}", f"-I{sources / 'PrivateInclude'}", f"-I{tmp_path}",
           "-c", str(src), "-o", "/dev/null"]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode != 0
    assert "Helium kernels (Cortex-M55, M85) round differently" in done.stderr


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None, reason="no arm-none-eabi-gcc")
@pytest.mark.skipif(importlib.util.find_spec("unicorn") is None, reason="unicorn not installed")
@pytest.mark.parametrize("core", ["cortex-m4f", "cortex-m7", "cortex-m0plus"])
def test_cmsis_sources_on_a_core_give_the_model_words(realised, sources, tmp_path, core):
    """CMSIS-DSP's C and the generated wrappers on emulated cores: the DSP-extension paths
    (M4F, M7) and the plain C paths with software float (M0+) give the model's words."""
    from recgen.cortexm.cmsis_variants import run_on_core

    c_files = _write(realised, tmp_path / "gen")
    inputs = {k: _inputs(cf, n=400)[0] for k, cf in realised.items()}
    outputs = run_on_core(sources, c_files, realised, inputs, tmp_path / "fw", core=core)
    for key, cf in realised.items():
        x = _inputs(cf, n=400)[0]
        model = arith.run(cf.kernel.function, np.asarray(cf.coefficients), cf.post_shift, x)
        assert np.array_equal(outputs[key].view(np.uint8), model.view(np.uint8)), key


def test_variant_parsing_keeps_cmsis_opt_in():
    from recgen.core.errors import InputError
    from recgen.pipeline import parse_variants

    assert parse_variants(["all"], cmsis=True) == ("f64", "f32", "q31", "q15")
    assert parse_variants(["q31,cmsis"], cmsis=True) == ("q31", *CMSIS_VARIANTS)
    with pytest.raises(InputError, match="cmsis_q31"):
        parse_variants(["cmsis_q31"])  # commands that run recgen's kernels refuse it


def test_build_needs_one_of_recgens_own_variants(tmp_path, capsys):
    from recgen.cli import main

    assert main(["build", "--variant", "cmsis", "-o", str(tmp_path / "out"), "-q"]) == 2
    assert "add q31, q15, f32, f64 or all" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_generate_writes_a_cmsis_folder_verify_names_it(tmp_path, capsys):
    from recgen.cli import main

    out = tmp_path / "g"
    assert main(["generate", "--variant", "cmsis_q31", "-o", str(out), "-q"]) == 0
    assert (out / "lab_15hp_rec_cmsis_q31.c").is_file()
    capsys.readouterr()
    assert main(["verify", str(out)]) == 2
    assert "CMSIS-DSP coefficient folder" in capsys.readouterr().err


def _sections(*specs: tuple[float, float, float]):
    """A cascade of (radius, angle, cumulative gain) sections, numerators (1 + z^-1)^2."""
    from recgen.core.filters import FilterIO
    from recgen.discrete.sos import Section, SosCascade

    secs = tuple(
        Section((1.0, 2.0, 1.0), (-2.0 * r * np.cos(t), r * r), zeros=(), poles=())
        for r, t, _ in specs
    )
    cum = tuple(c for _, _, c in specs)
    return SosCascade(
        sections=secs, cumulative=cum, gain=cum[-1], io=FilterIO("notch", 1e-3, 1.0, 1.0),
        norm="l1", target=1.0,
    )  # fmt: skip


def _one_section(radius: float, theta: float, cumulative: float):
    return _sections((radius, theta, cumulative))


def test_q15_pole_rounded_onto_the_circle_is_refused():
    """r = 0.99999: a2 = 0.99998 is 16383.7 steps of 2**-14 (postShift 1), so 1.0 in q15."""
    from recgen.core.errors import DesignError
    from recgen.discrete.sos import norm_of

    l1 = norm_of(_one_section(0.99999, 0.05, 1.0).rows(), "l1")
    casc = _one_section(0.99999, 0.05, 0.9 / l1)
    cf = realise(casc, "cmsis_q31", "t")  # 2**-30 steps resolve it
    assert cf.headroom_bits > 0
    with pytest.raises(DesignError, match=r"t \[cmsis_q15\].*radius 1 \(on or outside"):
        realise(casc, "cmsis_q15", "t")


def test_overscaled_section_is_refused_with_its_bound():
    """A stage whose L1 gain is 4 (numerator 4x the L1 scaling) cannot be proved."""
    from recgen.core.errors import DesignError
    from recgen.discrete.sos import norm_of

    l1 = norm_of(_one_section(0.9, 0.5, 1.0).rows(), "l1")
    casc = _sections((0.9, 0.5, 4.0 / l1), (0.5, 1.0, 4.0 / l1 * 1e-3))
    # stage 0 is not the last, so no output shift can help: 4 x 2**31 words and its truncation
    with pytest.raises(DesignError, match=r"stage 0's output can reach 8\.5899\d+e\+09 words"):
        realise(casc, "cmsis_q31", "t")


@pytest.mark.skipif(importlib.util.find_spec("cmsisdsp") is None, reason="cmsisdsp not installed")
def test_sheet_rows_are_the_wheels_error(lab):
    """The sheet's CMSIS error, recomputed from the wheel's own output words."""
    import cmsisdsp as dsp

    from recgen.fixedpoint.plans import bench_input, measured_rms_lsb
    from recgen.sheet.cmsis import cmsis_rows

    rows = {(r["filter"], r["variant"]): r for r in cmsis_rows(lab, ("cmsis_q31",))}
    assert len(rows) == 2
    for fr in lab.filters:
        row = rows[(fr.prefix, "cmsis_q31")]
        cf = realise(fr.cascade, "cmsis_q31", fr.prefix)
        impl = fr.implementations["q31"]
        x = bench_input(impl)
        st = dsp.arm_biquad_casd_df1_inst_q31()
        n = cf.num_stages
        words = np.asarray(cf.coefficients, np.int32)
        dsp.arm_biquad_cascade_df1_init_q31(st, n, words, np.zeros(4 * n, np.int32), cf.post_shift)
        y = np.asarray(dsp.arm_biquad_cascade_df1_q31(st, x)).astype(float)
        y_pu = y / 2.0**31 * cf.output_scale
        ref = signal.sosfilt(impl.design_sos(), impl.input_from_word(x))
        rms = np.sqrt(np.mean((y_pu - ref) ** 2)) / impl.lsb_pu
        assert float(row["cmsis_rms"]) == pytest.approx(rms, rel=5e-3)
        assert float(row["own_rms"]) == pytest.approx(measured_rms_lsb(impl), rel=5e-3)
        assert row["post_shift"] == str(cf.post_shift)


def test_sheet_section_renders_every_row(lab):
    from recgen.sheet.cmsis import cmsis_rows
    from recgen.sheet.render import environment

    rows = list(cmsis_rows(lab, ("cmsis_f32",)))
    rows.append({"filter": "x", "variant": "cmsis_q15", "own": "q15", "kernel": "",
                 "problem": "x [cmsis_q15]: no overflow proof | stage 0"})  # fmt: skip
    md = environment().get_template("sheet_cmsis.md.j2").render(cmsis=rows)
    table = [line for line in md.splitlines() if line.startswith("| ")]
    cells = {len(line.replace("\\|", "").split("|")) for line in table}
    assert len(table) == 1 + len(rows) and len(cells) == 1  # header and rows, same width
    html = environment().get_template("sheet_cmsis.html.j2").render(cmsis=rows)
    assert html.count("<tr>") == 1 + len(rows) and "no overflow proof | stage 0" in html
    assert environment().get_template("sheet_cmsis.md.j2").render(cmsis=[]) == ""
