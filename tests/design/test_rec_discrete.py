"""``[rec] design = "discrete"``: the discrete LQR/LQE/LTR REC and ``--compare`` (issue 20, 2).

Independent numbers: the LQR gain against a Riccati recursion iterated by
hand, the Kalman gain against python-control's ``dlqe``, the ZOH plant with
its fractional delay against an RK4 simulation of the continuous plant on a
fine step, the continuous view against the pipeline's own bilinear transform;
and one ``recgen build`` of the lab drive designed in discrete time with the
default damping floor (sampled damping, ``compare`` keys, bit-exact C).
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
import shutil
from pathlib import Path

import control
import numpy as np
import pytest
import tomlkit
from _shared import once

from recgen.cli import main
from recgen.commands.common import load_drive
from recgen.core.filters import ContinuousFilter, DiscreteZpk, FilterIO
from recgen.design.rec_discrete import (
    design_rec_discrete,
    discrete_plant,
    dlqe_gain,
    dlqr_gain,
    inverse_bilinear,
)
from recgen.discrete import discretize
from recgen.io.resources import example_config
from recgen.models import rec_design_plant

# a lightly damped mode behind a lag, sampled at 1 ms (numbers of the lab's size)
A2 = np.array([[0.95, 0.08, 0.0], [-0.4, 0.9, 0.05], [0.0, 0.0, 0.6]])
B2 = np.array([[0.0], [0.0], [1.0]])
C2 = np.array([[1.0, 0.3, 0.0]])


def _lab(**rec) -> object:
    d = load_drive(str(example_config("lab_15hp")))
    return dataclasses.replace(d, rec=dataclasses.replace(d.rec, **rec))


def test_dlqr_gain_is_the_riccati_fixed_point_iterated_by_hand():
    q = np.zeros((3, 3))
    q[1, 1] = 7.0
    p = np.zeros((3, 3))
    for _ in range(20000):  # P <- A'PA - A'PB (1 + B'PB)^-1 B'PA + Q
        bpa = B2.T @ p @ A2
        p = A2.T @ p @ A2 - bpa.T @ bpa / (1.0 + float((B2.T @ p @ B2)[0, 0])) + q
    k_hand = (B2.T @ p @ A2) / (1.0 + float((B2.T @ p @ B2)[0, 0]))
    np.testing.assert_allclose(dlqr_gain(A2, B2, 7.0, 1), k_hand, rtol=1e-9, atol=1e-12)


def test_dlqe_gain_is_python_controls_predictor_gain_over_a():
    m = dlqe_gain(A2, B2, C2, 3.0)
    l_pc, _, _ = control.dlqe(A2, B2, C2, np.array([[9.0]]), np.array([[1.0]]))
    np.testing.assert_allclose(A2 @ m, l_pc, rtol=1e-9, atol=1e-12)


def _rk4_samples(a, b, c, u, t, delay, steps):
    """Outputs c x(nT) of x' = a x + b u(t - delay), u held per sample, RK4 on T/steps."""
    h = t / steps
    x = np.zeros(a.shape[0])
    out = []
    for n in range(len(u)):
        out.append(float(c @ x))
        for j in range(steps):
            tt = n * t + j * h
            idx = int(np.floor((tt - delay) / t + 1e-9))  # the held sample the plant sees
            v = u[idx] if idx >= 0 else 0.0
            f = lambda x, v=v: a @ x + b * v  # noqa: E731
            k1 = f(x)
            k2 = f(x + 0.5 * h * k1)
            k3 = f(x + 0.5 * h * k2)
            k4 = f(x + h * k3)
            x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.array(out)


def test_zoh_plant_with_fractional_delay_matches_a_fine_step_simulation():
    drive = _lab(sample_time=1e-3)
    delay = 7.4e-3  # 7 whole samples + 0.4 ms
    plant = discrete_plant(drive, delay)
    assert (plant.whole_samples, round(plant.fraction * 1e4, 9)) == (7, 4.0)
    base = rec_design_plant(drive, delay="none").system
    a, b, c = (np.asarray(m, dtype=float) for m in (base.A, base.B[:, 0], base.C[0]))
    rng = np.random.default_rng(20)
    u = rng.standard_normal(60)
    fine = _rk4_samples(a, b, c, u, 1e-3, delay, 100)
    x = np.zeros(plant.a.shape[0])
    disc = []
    for v in u:
        disc.append(float((plant.c @ x)[0]))
        x = plant.a @ x + plant.b[:, 0] * v
    assert np.max(np.abs(np.array(disc) - fine)) <= 1e-9 * np.max(np.abs(fine)) + 1e-12


def test_continuous_view_is_the_inverse_of_the_pipelines_bilinear_transform():
    dz = DiscreteZpk(
        zeros=(0.0, 0.8, 0.95), poles=(0.45, 0.5 + 0.4j, 0.5 - 0.4j), gain=2.5
    )  # as the discrete REC comes out: a zero at the origin
    zc, pc, gc = inverse_bilinear(dz, 1e-3)
    view = ContinuousFilter(zc, pc, gc, FilterIO("rec", 1e-3, 2.0, 1.0, 0.67))
    df = discretize(view)  # the plain bilinear transform of the view ...
    assert sorted(df.poles, key=lambda z: (z.real, z.imag)) == pytest.approx(
        sorted(dz.poles, key=lambda z: (z.real, z.imag)), abs=1e-12
    )
    assert sorted(df.zeros, key=lambda z: z.real) == pytest.approx(sorted(dz.zeros), abs=1e-12)
    assert df.gain == pytest.approx(dz.gain, rel=1e-12)
    # ... and the discrete design itself is taken as it is, never transformed
    kept = discretize(dataclasses.replace(view, designed_discrete=dz))
    assert (kept.zeros, kept.poles, kept.gain, kept.prewarp) == (dz.zeros, dz.poles, 2.5, None)


def test_discrete_design_meets_its_own_lqr_target_and_stays_stable():
    rec = design_rec_discrete(_lab(design="discrete"))
    assert rec.design == "discrete" and rec.achieved_damping == pytest.approx(0.25, abs=1e-3)
    z = np.asarray(rec.discrete_model["poles_z"], dtype=complex)
    assert np.all(np.abs(z) < 1.0)
    # the delay as whole samples plus a fraction: floor(Td / T) whole ones
    whole = math.floor(rec.discrete_model["delay_s"] / 1e-3 + 1e-9)
    assert rec.discrete_model["whole_samples"] == whole
    # the view's DC gain is the discrete filter's H(z = 1): bilinear maps s = 0 to z = 1
    dz = rec.filter.designed_discrete
    h1 = dz.gain * np.prod([1 - x for x in dz.zeros]) / np.prod([1 - p for p in dz.poles])
    assert rec.filter.dc_gain == pytest.approx(float(np.real(h1)), rel=1e-9)


def test_an_unknown_design_is_bad_input(tmp_path):
    doc = tomlkit.parse(example_config("lab_15hp").read_text())
    doc["rec"]["design"] = "hybrid"
    path = tmp_path / "bad.toml"
    path.write_text(tomlkit.dumps(doc))
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        assert main(["inspect", str(path)]) == 2
    assert "design" in err.getvalue() and "Traceback" not in err.getvalue()


def _lab_doc():
    """The lab drive as the issue measures it: 8 ms plant delay, 1 ms, the default floor 0.2."""
    doc = tomlkit.parse(example_config("lab_15hp").read_text())
    doc["torque_regulator"]["delay"] = "8 ms"
    for key in ("damping_floor", "computation_delay", "design_delay"):
        if key in doc["rec"]:
            del doc["rec"][key]
    return doc


@pytest.fixture(scope="module")
def discrete_build(tmp_path_factory) -> dict:
    """``recgen build`` of the lab drive with design = "discrete" and the default floor."""
    if shutil.which("gcc") is None and shutil.which("clang") is None:
        pytest.skip("gcc/clang not found: install gcc or clang")

    def make(root: Path) -> dict:
        doc = _lab_doc()
        doc["rec"]["design"] = "discrete"
        cfg = root / "lab_discrete.toml"
        cfg.write_text(tomlkit.dumps(doc))
        out = root / "out"
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            rc = main(["build", str(cfg), "-o", str(out), "--variant", "f64,q31", "--quiet"])
        return {"rc": rc, "out": str(out)}

    return once(tmp_path_factory, "build-lab-discrete", make)


def _json(build: dict, name: str) -> dict:
    return json.loads((Path(build["out"]) / name).read_text())


def test_discrete_lab_build_passes_and_its_c_verifies_bit_exactly(discrete_build):
    assert discrete_build["rc"] == 0, (Path(discrete_build["out"]) / "sheet.md").read_text()
    verify = _json(discrete_build, "verify.json")
    assert verify["passed"] is True
    manifest = json.loads((Path(discrete_build["out"]) / "q31" / "manifest.json").read_text())
    (rec,) = [f for f in manifest["filters"] if f["role"] == "rec"]
    design = _json(discrete_build, "design.json")
    # the C is made of the discrete design's own roots: no bilinear transform, no prewarp
    assert rec["prewarp_rad_s"] is None
    key = lambda z: (round(z.real, 9), z.imag)  # noqa: E731
    poles = sorted((complex(*p) for p in rec["discrete"]["poles"]), key=key)
    mine = sorted((complex(*p) for p in design["rec"]["discrete_model"]["poles_z"]), key=key)
    assert len(poles) == len(mine) == design["rec"]["order"]
    for a, b in zip(poles, mine, strict=True):
        assert abs(a - b) <= 1e-12


def test_discrete_lab_design_holds_the_floor_as_it_runs(discrete_build):
    """Least resonant damping of the sampled REC loop, every variant, against the default floor.

    Measured: 0.256 with the 8 ms plant delay (the continuous design: 0.136 on the same
    sampled loop), the LQR target being 0.25.
    """
    design = _json(discrete_build, "design.json")
    assert design["rec"]["design"] == "discrete"
    floor = 0.2
    for loop in design["loops"]:
        if loop["compensation"] != "rec" or not loop["configured"]:
            continue
        for v, s in loop["sampled"].items():
            assert s["stable"], v
            assert s["min_resonant_damping"] >= floor, (v, s["min_resonant_damping"])
    cont = design["compare"]["designs"]["continuous"]
    disc = design["compare"]["designs"]["discrete"]
    assert disc["least_sampled_damping"] >= floor and disc["meets_floor"] is True
    assert disc["least_sampled_damping"] > cont["least_sampled_damping"]


def test_compare_json_has_both_designs_side_by_side(discrete_build):
    comp = _json(discrete_build, "design.json")["compare"]
    assert comp["configured"] == "discrete" and comp["damping_floor"] == 0.2
    keys = {
        "error",
        "order",
        "poles_rad_s",
        "zeros_rad_s",
        "poles_z",
        "zeros_z",
        "gain_z",
        "gain_at_resonance_db",
        "phase_at_resonance_deg",
        "loops",
        "least_sampled_damping",
        "meets_floor",
    }
    for kind in ("continuous", "discrete"):
        entry = comp["designs"][kind]
        assert keys <= entry.keys() and entry["error"] is None
        (loop,) = [lp for lp in entry["loops"] if lp["configured"]]
        assert set(loop["sampled"]) == {"f64", "f32", "q31", "q15"}
        for s in loop["sampled"].values():
            assert {"stable", "min_resonant_damping", "gain_margin_db", "phase_margin_deg"} <= set(
                s
            )
    sheet = (Path(discrete_build["out"]) / "sheet.md").read_text()
    assert "Continuous against discrete REC design" in sheet


def test_design_compare_on_the_continuous_lab_puts_both_in_design_json(tmp_path):
    cfg = tmp_path / "lab.toml"
    cfg.write_text(tomlkit.dumps(_lab_doc()))
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        rc = main(["design", str(cfg), "--compare", "--json", "--draws", "3", "--quiet"])
    data = json.loads(out.getvalue())
    comp = data["compare"]
    assert comp["configured"] == "continuous"
    cont, disc = comp["designs"]["continuous"], comp["designs"]["discrete"]
    # the configured design's column is the build's own sampled vetting
    (loop,) = [lp for lp in data["loops"] if lp["compensation"] == "rec" and lp["configured"]]
    least = min(s["min_resonant_damping"] for s in loop["sampled"].values())
    assert cont["least_sampled_damping"] == least
    # the lab REC designed for 8 ms, sampled at 1 ms: 0.136 continuous, 0.256 discrete (default
    # floor 0.2 here, so the continuous design fails as it runs: exit 1 with the reason)
    assert disc["least_sampled_damping"] >= 0.2 and disc["meets_floor"]
    assert disc["least_sampled_damping"] > cont["least_sampled_damping"]
    assert rc == (0 if cont["meets_floor"] else 1)
    assert cont["poles_z"] != disc["poles_z"] and disc["order"] == 3


def test_mill_discrete_rec_with_dc_block_implements_in_every_variant():
    from recgen.core.names import VARIANTS
    from recgen.pipeline import make_build

    d = load_drive(str(example_config("mill_stand")))
    d = dataclasses.replace(d, rec=dataclasses.replace(d.rec, design="discrete"))
    (fr,) = make_build(d, VARIANTS, vet=False, roles=("rec",)).filters
    assert fr.errors == {} and set(fr.implementations) == set(VARIANTS)
    assert d.rec.dc_block is not None and 1.0 in fr.discrete.zeros  # matched DC block
    assert abs(fr.discrete.dc_gain) <= 1e-12


def test_a_long_delay_line_is_reduced_to_the_filter_that_matters():
    """0.25 ms: 32 samples of delay, 35 states; balanced truncation keeps the three that act."""
    rec = design_rec_discrete(_lab(design="discrete", sample_time=0.25e-3))
    assert rec.full_order == 35 and rec.order == 3
    assert rec.reduction_error <= 1e-5


def test_noise_gain_is_the_h2_norm_of_what_runs():
    """Own cascade + Lyapunov against scipy's bilinear transform of the view (plain: exact)."""
    from recgen.design.rec import noise_gain

    rec = design_rec_discrete(_lab(design="discrete"))
    view = dataclasses.replace(rec.filter, designed_discrete=None)
    assert rec.noise_gain == pytest.approx(noise_gain(view), rel=1e-8)
