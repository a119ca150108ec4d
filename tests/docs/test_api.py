"""The Python API as docs/api.md shows it: every code block run in order, then checked.

The blocks run once per module in one namespace (one build of the lab drive).
The numbers are then held against independent ones: the REC's python-control
state space against the ContinuousFilter's own zpk response; the discrete
objects against the discrete zpk evaluated at ``e^{jwT}``; the closed loops'
poles against the vetting's; the plant's lightly damped pair against the
two-inertia resonance sqrt(K (1/J1 + 1/J2)); the ``.mat`` read back with
``scipy.io.loadmat`` against the build.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
from pathlib import Path

import numpy as np
import pytest
from scipy import io as sio
from scipy import signal

import recgen
from recgen.core.errors import InputError
from recgen.core.record import Build

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "api.md"


@pytest.fixture(scope="module")
def ns() -> dict:
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert len(blocks) >= 5
    names: dict = {}
    out = io.StringIO()
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        with contextlib.redirect_stdout(out):
            for block in blocks:
                exec(compile(block, str(DOC), "exec"), names)  # noqa: S102
    finally:
        os.chdir(cwd)
    names["__stdout__"] = out.getvalue()
    return names


def test_result_is_the_frozen_build_record(ns):
    result = ns["result"]
    assert isinstance(result, Build) and result.variants == ("f32", "q31")
    with pytest.raises(AttributeError):
        result.variants = ("f64",)  # frozen
    assert "lab_15hp ('f32', 'q31')" in ns["__stdout__"]


def test_a_stage_adds_its_typed_report_and_leaves_the_record_as_it_was(ns):
    """verify_stage on the api's result: both q31 filters bit-exact against the reference
    model (the C compiled through cffi), the report on a new record, the old one untouched."""
    from recgen.stages import VerifyReport

    report, verified = ns["report"], ns["verified"]
    assert isinstance(report, VerifyReport) and report.ran and report.passed
    assert [(f.name, f.variant, f.bit_exact) for f in report.filters] == [
        ("lab_15hp_rec", "q31", True),
        ("lab_15hp_notch", "q31", True),
    ]
    assert verified.verification is report and ns["result"].verification is None
    assert "True [('lab_15hp_rec', True), ('lab_15hp_notch', True)]" in ns["__stdout__"]


def test_dict_is_validated_as_the_file(ns):
    drive = ns["drive"]
    sections = dict(ns["sections"])
    sections["mechanics"] = {**sections["mechanics"], "stiffness": "2215800 lbf*in/rad"}
    assert recgen.load(sections) == drive  # the same per-unit drive
    assert "<dict>: [mechanics] stiffness" in ns["__stdout__"]
    with pytest.raises(InputError, match="not int"):
        recgen.load(3)


def test_rec_state_space_is_the_continuous_zpk(ns):
    result, w = ns["result"], ns["w"]
    h = ns["rec"].frequency_response(w).complex.ravel()
    ref = result.rec.filter.frequency_response(w)
    assert ns["rec"].dt == 0
    np.testing.assert_allclose(h, ref, rtol=1e-9, atol=0)


@pytest.mark.parametrize("role", ["rec", "notch"])
def test_discrete_objects_have_dt_and_the_discrete_zpk(ns, role):
    result = ns["result"]
    f = result.filter(role)
    df, ts = f.discrete, f.continuous.sample_time
    w = np.geomspace(1.0, 0.45 * 2 * np.pi / ts, 120)
    z = np.exp(1j * w * ts)
    # H(z) = gain prod(1 - z_i / z) / prod(1 - p_i / z), per unit in and out
    ref = np.full(z.shape, df.gain, dtype=complex)
    for zi in df.zeros:
        ref *= 1 - zi / z
    for pi in df.poles:
        ref /= 1 - pi / z
    design = result.filter_ss(role, "discrete")
    assert design.dt == ts
    np.testing.assert_allclose(design.frequency_response(w).complex.ravel(), ref, rtol=1e-8)
    for v in ("f64", "f32", "q31"):
        stored = result.filter_ss(role, v)
        assert stored.dt == ts
        got = stored.frequency_response(w).complex.ravel()
        np.testing.assert_allclose(got, ref, rtol=1e-3, atol=1e-3)  # coefficient quantisation
        _, h = signal.sosfreqz(result.sos(role, v), worN=w * ts)
        np.testing.assert_allclose(got, h, rtol=1e-9, atol=1e-12)


def test_loops_have_the_vetted_poles(ns):
    result, loops = ns["result"], ns["loops"]
    configured = [lr for lr in result.design.loops if lr.configured]
    assert {lr.compensation for lr in configured} == set(loops)
    for lr in configured:
        ev = np.linalg.eigvals(loops[lr.compensation].A)
        ref = np.array(lr.closed_loop_poles)
        assert len(ev) == len(ref)
        for p in ref:
            assert np.min(np.abs(ev - p)) <= 1e-9 * max(abs(p), 1.0)
        dc = loops[lr.compensation].frequency_response([1e-4]).complex[0, 0, 0]
        assert abs(dc - 1.0) < 1e-3  # the speed follows its reference (integral action)


def test_plant_resonance_is_the_two_inertia_one(ns):
    mech = ns["drive"].mechanics
    w0 = np.sqrt(mech.stiffness * (1 / mech.motor_inertia + 1 / mech.load_inertia))
    poles = np.linalg.eigvals(ns["plant"].A)
    pair = poles[np.argmin(np.abs(np.abs(poles.imag) - w0))]
    assert abs(abs(pair) - w0) / w0 < 1e-3 and pair.real < 0
    assert list(ns["plant"].input_labels) == ["tau_ref", "tau_load"]


def test_matlab_files_hold_the_build_and_are_reproducible(ns, tmp_path):
    result, mat, script = ns["result"], ns["mat"], ns["script"]
    data = sio.loadmat(mat)
    np.testing.assert_array_equal(data["plant_A"], result.plant.A)
    for role in ("rec", "notch"):
        cf = result.filter(role).continuous
        z, p, k = data[f"{role}_z"].ravel(), data[f"{role}_p"].ravel(), data[f"{role}_k"].item()
        w = np.geomspace(1.0, 2000.0, 50)
        _, h = signal.freqs_zpk(z, p, k, w)
        np.testing.assert_allclose(h, cf.frequency_response(w), rtol=1e-12)
        assert data[f"{role}_Ts"].item() == cf.sample_time
        for v in ("f64", "f32", "q31", "q15"):
            np.testing.assert_array_equal(data[f"{role}_sos_{v}"], result.sos(role, v))
    text = script.read_text()
    assert "load(fullfile(fileparts(mfilename('fullpath')), 'lab_15hp.mat'))" in text
    assert "rec = ss(zpk(S.rec_z(:), S.rec_p(:), S.rec_k));" in text
    assert "notch_q15 = ss(tf(S.notch_sos_q15(i, 1:3), S.notch_sos_q15(i, 4:6), notch_Ts))" in text
    again = recgen.export.matlab(result, tmp_path / "lab_15hp")
    assert again[0].read_bytes() == mat.read_bytes() and again[1].read_text() == text
    with pytest.raises(InputError, match="MATLAB script"):
        recgen.export.matlab(result, tmp_path / "lab-15hp.mat")


def test_rich_display_shows_the_summary_and_the_loci(ns):
    result = ns["result"]
    page = result._repr_html_()
    q31 = result.implementation("rec", "q31")
    assert f"0x{q31.crc32:08X}" in page and "lab_15hp_notch" in page
    assert page.count("<svg") == len(result.design.loci) >= 3
    assert "stable" in page


def test_work_torque_loops_with_feedforward_follow_the_vetting(ns):
    """The other regulator structure (K2 on the reference, a feed-forward state): the loops'
    poles are the vetting's plus the feed-forward's -Tm, and the speed response is the
    vetting's closed-loop formula (Pade delay) to 1e-9."""
    from recgen.design.delay_budget import loop_regulator
    from recgen.design.loop_plant import plant_model
    from recgen.design.loop_vetting import _Blocks
    from recgen.models.speed_regulator import speed_gains

    sections = dict(ns["sections"])
    sections["mechanics"] = {**sections["mechanics"], "stiffness": "2215800 lbf*in/rad"}
    sections["speed_regulator"] = {
        "type": "work_torque",
        "closed_loop": "10 rad/s",
        "feedforward": "40 rad/s",
    }
    result = recgen.build(sections, variants="q31")
    drive = result.drive
    plant = plant_model(drive.mechanics, loop_regulator(drive))
    jt = drive.mechanics.total_inertia
    w = np.geomspace(1.0, 3000.0, 60)
    for lr in (lr for lr in result.design.loops if lr.configured):
        comp = lr.compensation
        loop = result.loops[comp]
        ev = np.linalg.eigvals(loop.A)
        extra = [p for p in ev if np.min(np.abs(np.array(lr.closed_loop_poles) - p)) > 1e-6]
        assert len(ev) == len(lr.closed_loop_poles) + 1 and np.allclose(extra, [-40.0])
        filt = {"none": None, "rec": result.rec.filter, "notch": result.notch.filter}[comp]
        gains = speed_gains(drive.speed_regulator, jt, result.rec_derate if comp == "rec" else 1)
        _, speed = _Blocks.of(plant, filt, comp, gains, jt).closed_loop(w, exact=False)
        got = loop.frequency_response(w).complex[0, 0]
        np.testing.assert_allclose(got, speed, rtol=1e-9)


def test_build_runs_with_one_blas_thread_whatever_numpy_was_started_with(monkeypatch):
    """A notebook imported numpy (and OpenBLAS's pool of one thread per core) first: the
    build limits the pool to one thread while it runs and gives it back afterwards."""
    from threadpoolctl import threadpool_info, threadpool_limits

    import recgen
    from recgen import api
    from recgen.io.resources import example_config

    seen = []
    real = api.make_build

    def spy(*args, **kwargs):
        seen.extend(p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas")
        return real(*args, **kwargs)

    monkeypatch.setattr(api, "make_build", spy)

    def pools():
        return {
            p["filepath"]: p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"
        }

    with threadpool_limits(limits=2, user_api="blas"):  # as a default pool on 2 cores
        before = pools()
        recgen.build(example_config("lab_15hp"), variants="f64")
        after = pools()
    assert seen and set(seen) == {1}
    assert before and all(after[lib] == n for lib, n in before.items())  # given back


def test_a_cmsis_variant_is_refused_with_where_to_get_it():
    """recgen.build makes recgen's own variants; a CMSIS-DSP one is named, with the command."""
    import recgen
    from recgen.core.errors import InputError
    from recgen.io.resources import example_config

    with pytest.raises(InputError, match=r"recgen generate CONFIG --variant cmsis_q31"):
        recgen.build(example_config("lab_15hp"), variants=("f64", "cmsis_q31"))
