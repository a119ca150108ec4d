"""Rounding without the saturation test: where the generator uses it.

The helpers themselves (``recgen_round_i32`` / ``recgen_round_res_i32``: the
exact floor wherever it fits int32, its low 32 bits outside, nothing undefined)
are checked beside the saturating ones in tests/firmware/test_runtime_round_sat.py. The
generator emits the ``_nosat`` section steps only where
:func:`recgen.fixedpoint.inrange.saturation_proof` holds; a section without the
proof keeps the saturating step, and on inputs that saturate it the C still
equals the reference bit for bit, while the same filter forced onto the
``_nosat`` steps does not (the choice matters).
"""

from __future__ import annotations

import ctypes
import re
import subprocess

import numpy as np
import pytest
from _arith_cases import lab_notch, lab_rec, notch
from cinfra import require, run_process

from recgen.codegen import emit, render_filter, runtime_files
from recgen.discrete import discretize, to_sos
from recgen.fixedpoint import analyse_bounds, implement, simulate
from recgen.fixedpoint.inrange import SaturationProof, saturation_proof
from recgen.verify.build import STRICT_FLAGS

SHA = "cd" * 32


def _hf_notch():
    """A notch at 0.64 Nyquist: its poles give a1 + a2 > 0 (init_steady only rounded)."""
    return notch(2000.0, 0.0, 0.2)


#: prefix -> (filter, norm, variant): the saturating steps kept (all or some sections)
UNPROVED = {
    "rec_linf_q31": (lab_rec, "linf", "q31"),  # feedback section proved, carry section not
    "rec_linf_q15": (lab_rec, "linf", "q15"),
    "notch_linf_q31": (lab_notch, "linf", "q31"),
    "notch_l2_q15": (lab_notch, "l2", "q15"),
    "hf_notch_q31": (_hf_notch, "l1", "q31"),
    "hf_notch_q15": (_hf_notch, "l1", "q15"),
    "rec_l1_q31": (lab_rec, "l1", "q31"),  # proved: every section _nosat
    "rec_l1_q15": (lab_rec, "l1", "q15"),
}


def _impl(prefix: str):
    make, norm, variant = UNPROVED[prefix]
    return implement(to_sos(discretize(make()), norm), variant)


def _build(tmp_path, impls, proof=None, flags=()):
    require("gcc")
    files = dict(runtime_files())
    for prefix, impl in impls.items():
        if proof is not None:  # the emitter with a forced proof (the test's teeth)
            with pytest.MonkeyPatch.context() as mp:
                mp.setattr(emit, "saturation_proof", lambda _impl: proof)
                files.update(render_filter(impl, prefix, recgen_version="0", design_sha256=SHA))
        else:
            files.update(render_filter(impl, prefix, recgen_version="0", design_sha256=SHA))
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    lib = tmp_path / "libf.so"
    srcs = [str(tmp_path / f"{p}.c") for p in impls]
    cmd = ["gcc", *STRICT_FLAGS, *flags, "-O2", "-fPIC", "-shared", "-o", str(lib), *srcs]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return ctypes.CDLL(str(lib)), files


def _saturating_inputs(impl, n=1201):
    """Worst cases of every section output (odd length: the unrolled loop's tail), noise, step."""
    rep = analyse_bounds(impl)
    rng = np.random.default_rng(3)
    pu = impl.input_full_scale
    words = [rep.worst_case_words(f"s{i}.y", n) for i in range(len(impl.sections))]
    words.append(impl.to_word(rng.uniform(-pu, pu, n)))
    words.append(impl.to_word(np.where(np.arange(n) % 400 < 200, pu, -pu)))
    return words


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    impls = {p: _impl(p) for p in UNPROVED}
    lib, files = _build(tmp_path_factory.mktemp("unproved"), impls)
    return lib, files, impls


def test_generator_emits_nosat_exactly_where_proved(built):
    _, files, impls = built
    for prefix, impl in impls.items():
        proof = saturation_proof(impl)
        calls = re.findall(r"v = (recgen_df1\w*_step\w*)\(", files[f"{prefix}.c"])
        assert len(calls) == len(impl.sections), prefix
        for ok, call in zip(proof.sections, calls, strict=True):
            assert call.endswith("_nosat") == ok, (prefix, call)
        assert ("proves the" in files[f"{prefix}.c"]) == any(proof.sections), prefix
    # the rules: L-inf leaves the REC's carry section without proof, L1 proves both,
    # a1 + a2 > 0 (the high notch) keeps the saturation although its bound holds
    assert saturation_proof(impls["rec_linf_q31"]).sections == (True, False)
    assert saturation_proof(impls["rec_l1_q31"]).sections == (True, True)
    hf = impls["hf_notch_q31"]
    assert sum(hf.sections[0].a) > 0 and analyse_bounds(hf).overflow_free
    assert saturation_proof(hf).sections == (False,)


@pytest.mark.parametrize("prefix", sorted(UNPROVED))
def test_c_equals_the_reference_with_and_without_the_proof(built, prefix):
    lib, _, impls = built
    impl = impls[prefix]
    for x in _saturating_inputs(impl):
        np.testing.assert_array_equal(run_process(lib, prefix, impl.variant, x), simulate(impl, x))
    x0 = impl.to_word(np.array([0.4 * impl.input_full_scale]))[0]
    xs = np.full(201, x0)
    y = run_process(lib, prefix, impl.variant, xs, steady=x0)
    np.testing.assert_array_equal(y, simulate(impl, xs, steady=x0))


def test_init_steady_then_worst_cases_stay_within_the_proved_bounds(built):
    """init_steady at -/+ full scale, then a changing input: the proof's claim for _nosat.

    The bounds cover the samples after ``init_steady`` because it sets an exact fixed
    point of the step (a1 + a2 <= 0); from either end of full scale, each section's
    worst-case input and its negation keep every proved section's output within its
    bound, and the C (init_steady, then _process) equals the reference.
    """
    lib, _, impls = built
    checked = 0
    for prefix, impl in impls.items():
        rep = analyse_bounds(impl)
        proved = saturation_proof(impl).sections
        if not any(proved):
            continue
        info = np.iinfo(impl.to_word(np.zeros(1)).dtype)
        ws = [rep.worst_case_words(f"s{j}.y", 601) for j in range(len(impl.sections))]
        xs = np.stack([*ws, *(np.where(w == info.max, info.min, info.max) for w in ws)])
        for x0 in (info.min, info.max):
            y, peak = simulate(impl, xs, steady=x0, trace=True)
            for i, ok in enumerate(proved):
                bound = rep.node(f"s{i}.y").bound
                assert not ok or np.max(peak[f"s{i}.y"]) <= bound, (prefix, i, x0)
            for row, want in zip(xs, y, strict=True):
                np.testing.assert_array_equal(
                    run_process(lib, prefix, impl.variant, row, steady=x0), want
                )
            checked += 1
    assert checked >= 8  # rec_linf_q31/q15, rec_l1_q31/q15, two ends each


def test_forcing_nosat_without_the_proof_changes_the_words(tmp_path):
    """The saturating steps matter where the proof fails: forced off, the C leaves the spec."""
    impl = _impl("notch_linf_q31")
    forced = SaturationProof((True,) * len(impl.sections))
    lib, files = _build(tmp_path, {"forced": impl}, proof=forced)
    assert "recgen_df1w_i32_step_nosat" in files["forced.c"]
    x = _saturating_inputs(impl)[0]
    assert not np.array_equal(run_process(lib, "forced", impl.variant, x), simulate(impl, x))


def test_one_sample_block_loop_gives_the_same_words(tmp_path):
    """RECGEN_PROCESS_PAIRS=0 (the ARMv6-M default) runs _process one sample per pass."""
    impls = {p: _impl(p) for p in ("rec_l1_q31", "rec_l1_q15")}
    lib, files = _build(tmp_path, impls, flags=("-DRECGEN_PROCESS_PAIRS=0",))
    assert "#if RECGEN_PROCESS_PAIRS" in files["rec_l1_q31.c"]
    for prefix, impl in impls.items():
        for x in _saturating_inputs(impl, n=301):
            np.testing.assert_array_equal(
                run_process(lib, prefix, impl.variant, x), simulate(impl, x)
            )
