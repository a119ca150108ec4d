"""The fit's model is the drive as the log samples it (recgen.identify.model).

Checked against the definition of sampling, independently of the state space:
the response from a held input ``u[k]`` to the output's samples is the alias
sum ``sum_m H(s_m) G(s_m) e^{-s_m Td}``, ``s_m = j (w + m 2 pi / T)``, of the
continuous two-inertia formulas (the docstring of recgen.identify.fit), here
summed over 2 x 4000 images (the terms fall as 1/m^3: the tail is below 1e-8
of the response). A whole-sample delay, two fractional ones (7.5 ms, the mill
stand's, and 6.25 ms), a speed sensor lag, both regulator orders and a chain
of two modes.
"""

from __future__ import annotations

import numpy as np
import pytest

from recgen.identify.fit import model_response

T = 1e-3
W = np.linspace(6.0, 1570.0, 40)
MILL = dict(resonance=114.0, antiresonance=69.0, inertia=0.71, damping_ratio=0.01,
            bandwidth=200.0, regulator_damping=0.6, delay=0.0075, speed_delay=0.0)  # fmt: skip


def _continuous(p: dict, s: np.ndarray, order: int):
    """The continuous (G_torque, G_speed) without hold and delay: the two-inertia
    formulas, or for two modes the product of the speed's factors and the first
    shaft's ``1 - J1 s G_w``."""
    if order == 1:
        reg = p["bandwidth"] / (s + p["bandwidth"])
    else:
        wr, zr = p["bandwidth"], p["regulator_damping"]
        reg = wr * wr / (s * s + 2.0 * zr * wr * s + wr * wr)
    modes = [(p["resonance"], p["antiresonance"], p["damping_ratio"])]
    if "resonance_2" in p:
        modes.append((p["resonance_2"], p["antiresonance_2"], p["damping_ratio_2"]))
    mobility = 1.0 / (p["inertia"] * s)
    j1 = p["inertia"]
    for w0, wz, z in modes:
        num = (w0 / wz) ** 2 * (s * s + 2.0 * z * wz * wz / w0 * s + wz * wz)
        mobility = mobility * num / (s * s + 2.0 * z * w0 * s + w0 * w0)
        j1 *= (wz / w0) ** 2
    return reg * (1.0 - j1 * s * mobility), reg * mobility


def _alias_sum(p: dict, order: int, images: int = 4000):
    m = np.arange(-images, images + 1)
    s = 1j * (W[:, None] + m[None, :] * 2.0 * np.pi / T)
    hold = (1.0 - np.exp(-s * T)) / (s * T)
    g_t, g_w = _continuous(p, s, order)
    t_delay = np.exp(-s * p["delay"])
    w_delay = np.exp(-s * (p["delay"] + p["speed_delay"]))
    return (hold * g_t * t_delay).sum(axis=1), (hold * g_w * w_delay).sum(axis=1)


@pytest.mark.parametrize(
    ("change", "order"),
    [
        ({}, 1),
        ({"delay": 0.008}, 1),
        ({"delay": 0.00625, "speed_delay": 0.0005}, 1),
        ({}, 2),
        ({"regulator_damping": 1.0}, 2),  # a repeated pole: the solved, not the modal, path
        ({"resonance_2": 446.0, "antiresonance_2": 400.0, "damping_ratio_2": 0.02}, 1),
    ],
)
def test_the_model_is_the_alias_sum_of_the_sampled_drive(change, order):
    p = dict(MILL, **change)
    want_t, want_w = _alias_sum(p, order)
    got_t, got_w = model_response(p, W, T, order)
    np.testing.assert_allclose(got_t, want_t, rtol=2e-7)
    np.testing.assert_allclose(got_w, want_w, rtol=2e-7)


def test_the_images_are_what_the_continuous_model_left_out():
    """Above 1000 rad/s the images are 0.4-3 % of the motor speed (whose FRF noise was
    8e-4 in the mill's 7.5 ms notch-loop round trip) and change sign with the delay's
    half sample: what the continuous ``H G e^{-s Td}`` missed (issue 21)."""
    s = 1j * W
    hold = (1.0 - np.exp(-s * T)) / (s * T)
    top = W > 1000.0
    for delay, sign in ((0.0075, 1.0), (0.008, -1.0)):
        p = dict(MILL, delay=delay)
        g_w = _continuous(p, s, 1)[1] * hold * np.exp(-s * delay)
        ratio = model_response(p, W, T, 1)[1] / g_w
        assert np.all(np.abs(ratio[top] - 1.0) > 0.003)
        assert np.all(np.abs(ratio[top] - 1.0) < 0.05)
        assert np.all(np.sign(ratio[top].real - 1.0) == sign)
