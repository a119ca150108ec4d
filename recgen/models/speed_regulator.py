"""Speed regulators (thesis 3.1.4, 4.4): conventional and work-torque.

Conventional: inner proportional ``tau_ref = K3 (u_o - w_m)`` with
``K3 = J wi``; outer PI with lead cancelling the inner pole,
``u_o = K1 (int(e) + K2 e)``, ``K2 = 1/wi``, ``K1 = wo``.
Work-torque: lead in the reference path only,
``u_o = K1 int(w_ref - w_m) + K2 w_ref``; critically damped at wc with
``wi = 2 wc``, ``K3 = J wi``, ``K1 = wc/2``, ``K2 = 1/2``; optional
feedforward ``s J / (1 + s/Tm)`` of the reference into the torque reference
(then ``K2 = 1``).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from recgen.core.drive import SpeedRegulator

__all__ = ["SpeedGains", "speed_gains", "outer_regulator", "feedforward"]


@dataclass(frozen=True)
class SpeedGains:
    """Regulator gains in per unit (K3 in pu torque per pu speed)."""

    kind: str
    k1: float
    k2: float
    k3: float
    feedforward: float | None = None  # Tm, rad/s


def speed_gains(reg: SpeedRegulator, inertia: float, derate: float = 1.0) -> SpeedGains:
    """Gains from the configured rates and the total per-unit inertia.

    ``derate`` multiplies the inner gain K3 (REC without reference input,
    thesis 6.6: derate by |1 - R2(0)|).
    """
    if reg.kind == "conventional":
        return SpeedGains("conventional", reg.outer, 1.0 / reg.inner, inertia * reg.inner * derate)
    if reg.kind == "work_torque":
        wc = reg.closed_loop if reg.closed_loop is not None else reg.outer * 2.0
        k2 = 1.0 if reg.feedforward else 0.5
        return SpeedGains("work_torque", wc / 2.0, k2, inertia * 2.0 * wc * derate, reg.feedforward)
    raise ValueError(f"unknown speed regulator kind {reg.kind!r}")


def outer_regulator(gains: SpeedGains) -> control.StateSpace:
    """Outer loop: inputs ``[w_ref, w_motor]`` -> ``u_o`` (the inner loop's speed reference).

    One integrator state. Conventional: ``K1 (int(e) + K2 e)``; work-torque:
    ``K1 int(e) + K2 w_ref``.
    """
    k1, k2 = gains.k1, gains.k2
    a = np.zeros((1, 1))
    b = np.array([[1.0, -1.0]])
    c = np.array([[k1]])
    if gains.kind == "conventional":
        d = np.array([[k1 * k2, -k1 * k2]])
    else:
        d = np.array([[k2, 0.0]])
    return control.ss(
        a, b, c, d, inputs=["w_ref", "w_motor"], outputs=["u_o"], states=["speed_integral"]
    )


def feedforward(gains: SpeedGains, inertia: float) -> control.StateSpace | None:
    """Work-torque reference feedforward ``s J / (1 + s/Tm)``, or None."""
    if gains.feedforward is None:
        return None
    tm = gains.feedforward
    # s J/(1+s/Tm) = J Tm s/(s+Tm) = J Tm (1 - Tm/(s+Tm))
    return control.ss(
        [[-tm]],
        [[1.0]],
        [[-inertia * tm * tm]],
        [[inertia * tm]],
        inputs=["w_ref"],
        outputs=["tau_ff"],
        states=["feedforward"],
    )
