"""Campbell table: thesis table 11-3 arithmetic, and the mill's 10/5 closed loop.

The closed-loop resonance is computed here from first principles (own state
matrices of the two-inertia plant, torque lag, 1st-order Pade delay and the
conventional speed regulator, thesis 3.1.4), independent of recgen.design.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from recgen.commands.common import load_drive
from recgen.core.errors import InputError
from recgen.io.resources import example_config
from recgen.sheet.campbell import HARMONICS, campbell_line, campbell_table, electrical_base_hz

MILL_BASE_RAD_S = 250.0 * 2.0 * math.pi / 60.0  # 250 rpm


def test_mill_base_frequency_is_8_33_hz():
    # 2 pole pairs x 250 rpm / 60 = 8.333 Hz (thesis table 11-3 prints 8.30)
    assert electrical_base_hz(2, MILL_BASE_RAD_S) == pytest.approx(25.0 / 3.0, rel=1e-12)


def test_table_11_3_by_its_own_arithmetic():
    line = campbell_line("10/5 none", 2 * math.pi * 20.0, 2, MILL_BASE_RAD_S)
    by_h = {r.harmonic: r for r in line.rows}
    assert tuple(by_h) == HARMONICS
    # n = 20 Hz / (h * 8.333 Hz): x24 0.10, x12 0.20, x6 0.40, x2 1.20, x1 2.40
    for h, pu in ((24, 0.10), (12, 0.20), (6, 0.40), (2, 1.20), (1, 2.40)):
        assert by_h[h].speed_pu == pytest.approx(pu, rel=1e-12)
        assert by_h[h].electrical_hz == pytest.approx(20.0 / h, rel=1e-12)
        assert by_h[h].speed_rpm == pytest.approx(pu * 250.0, rel=1e-12)
    # thesis rounding: 0.83 Hz, 1.67 Hz, 3.33 Hz ripple fundamentals
    assert round(by_h[24].electrical_hz, 2) == 0.83
    assert round(by_h[6].electrical_hz, 2) == 3.33
    # with the thesis' own 8.30 Hz base the x6 speed becomes its printed 0.40 (0.4016)
    assert 20.0 / (6 * 8.30) == pytest.approx(by_h[6].speed_pu, abs=0.002)


def _mill_closed_loop_poles(inner: float, outer: float) -> np.ndarray:
    """Closed-loop poles, mill 2-inertia + 200 rad/s lag + 8 ms 1st-order Pade, no REC."""
    drive = load_drive(example_config("mill_stand"))
    m, reg = drive.mechanics, drive.torque_regulator
    j1, j2, k, damp = m.motor_inertia, m.load_inertia, m.stiffness, m.damping
    jt = j1 + j2
    tr, td = reg.bandwidth, reg.delay
    k3, k1, k2 = jt * inner, outer, 1.0 / inner
    # states: pade x_p, lag tau_a, dtheta, w1, w2, integral of speed error
    # Pade 1: y = -u + (4/td) x_p with x_p' = -(2/td) x_p + u  -> (1 - s td/2)/(1 + s td/2)
    a = np.zeros((6, 6))
    b_u = np.zeros(6)
    a[0, 0] = -2.0 / td
    b_u[0] = 1.0
    # lag: tau_a' = tr (pade_out - tau_a), pade_out = -u + (4/td) x_p
    a[1, 0] = tr * 4.0 / td
    a[1, 1] = -tr
    b_u[1] = -tr
    a[2, 3], a[2, 4] = 1.0, -1.0
    a[3, 1], a[3, 2], a[3, 3], a[3, 4] = 1.0 / j1, -k / j1, -damp / j1, damp / j1
    a[4, 2], a[4, 3], a[4, 4] = k / j2, damp / j2, -damp / j2
    a[5, 3] = -1.0  # integral of (0 - w1)
    # u = tau_ref = k3 (k1 (xi + k2 (-w1)) - w1)
    gain = np.zeros(6)
    gain[5] = k3 * k1
    gain[3] = -k3 * (k1 * k2 + 1.0)
    return np.linalg.eigvals(a + np.outer(b_u, gain))


def test_mill_10_5_uncompensated_x6_near_0_40_pu():
    drive = load_drive(example_config("mill_stand"))
    poles = _mill_closed_loop_poles(10.0, 5.0)
    # resonant pair: complex, natural frequency between 2x outer and 3x open-loop resonance
    res = [p for p in poles if p.imag > 0 and 10.0 < abs(p) < 3 * drive.mechanics.resonance]
    res.sort(key=lambda p: -p.real / abs(p))  # least damped first
    w_cl = abs(res[0])
    zeta = -res[0].real / w_cl
    assert w_cl / (2 * math.pi) == pytest.approx(20.0, abs=1.0)  # thesis: "about 20 Hz"
    assert 0.0 <= zeta < 0.02  # on the edge of stability
    (line,) = campbell_table([("10/5 none", w_cl, zeta)], drive.pole_pairs, drive.speed_base)
    x6 = next(r for r in line.rows if r.harmonic == 6)
    assert x6.speed_pu == pytest.approx(0.40, abs=0.02)
    assert x6.speed_rpm == pytest.approx(100.0, abs=5.0)  # thesis: 97.5 rpm


def test_lab_open_loop_resonance():
    drive = load_drive(None)
    (line,) = campbell_table(
        [("open loop", drive.mechanics.resonance, None)], drive.pole_pairs, drive.speed_base
    )
    # 150 rpm, 2 pole pairs: 5 Hz at 1 pu; w0 292 rad/s = 46.5 Hz -> x6 at 1.55 pu
    x6 = next(r for r in line.rows if r.harmonic == 6)
    assert line.resonance_hz == pytest.approx(46.5, abs=0.1)
    assert x6.speed_pu == pytest.approx(line.resonance_hz / 30.0, rel=1e-12)


def test_missing_pole_pairs_names_the_field():
    with pytest.raises(InputError, match="pole_pairs"):
        campbell_line("x", 100.0, None, MILL_BASE_RAD_S)
    with pytest.raises(InputError, match="speed_base"):
        campbell_line("x", 100.0, 2, None)


def test_mill_sheet_campbell_has_the_10_5_row():
    # the sheet's Campbell context for examples/mill_stand.toml (other_rates = 10/5) carries
    # the uncompensated 10/5 loop, its resonance equal to the independent pole computation
    from recgen.design.loop_vetting import vet_drive
    from recgen.sheet.context import campbell_context

    drive = load_drive(example_config("mill_stand"))
    ctx = campbell_context(drive, vet_drive(drive, None, 1.0, None))
    (line,) = [x for x in ctx["lines"] if x["label"].endswith("no compensation, 10/5 rad/s")]
    poles = _mill_closed_loop_poles(10.0, 5.0)
    res = min(
        (p for p in poles if p.imag > 0 and 10.0 < abs(p) < 3 * drive.mechanics.resonance),
        key=lambda p: -p.real / abs(p),
    )
    assert float(line["resonance_hz"]) == pytest.approx(abs(res) / (2 * math.pi), rel=2e-3)
    x6 = float(line["cells"][HARMONICS.index(6)]["speed_pu"])
    assert x6 == pytest.approx(0.40, abs=0.01)  # thesis table 11-3 by its own arithmetic
    # stable with the Pade model, just unstable with the exact delay (domain brief, ch. 11)
    assert line["note"] == "UNSTABLE with the exact delay"
