"""Torque regulator: its lag (first order Tr/(s+Tr), or second order) behind the Pade delay."""

from __future__ import annotations

import control
import numpy as np

from recgen.core.drive import TorqueRegulator
from recgen.models.pade import pade_delay

__all__ = ["torque_lag", "regulator_lag", "torque_path"]


def torque_lag(bandwidth: float, order: int = 1, damping: float = 0.7) -> control.StateSpace:
    """The regulator's lag; its last state ``tau_a`` is the applied (air-gap) torque.

    ``order=1``: ``Tr/(s+Tr)``. ``order=2``: ``wr^2/(s^2 + 2 zr wr s + wr^2)``
    realised as ``q' = wr (u - tau_a) - 2 zr wr q``, ``tau_a' = wr q`` (``q``
    the applied torque's rate over wr: both states of the same size).
    """
    if order == 1:
        return control.ss(
            [[-bandwidth]],
            [[bandwidth]],
            [[1.0]],
            [[0.0]],
            inputs=["tau_ref"],
            outputs=["tau_a"],
            states=["tau_a"],
        )
    if order != 2:
        raise ValueError(f"torque regulator order must be 1 or 2, not {order!r}")
    wr = bandwidth
    return control.ss(
        [[-2.0 * damping * wr, -wr], [wr, 0.0]],
        [[wr], [0.0]],
        [[0.0, 1.0]],
        [[0.0]],
        inputs=["tau_ref"],
        outputs=["tau_a"],
        states=["tau_rate", "tau_a"],
    )


def regulator_lag(reg: TorqueRegulator) -> control.StateSpace:
    """:func:`torque_lag` of the configured regulator (its order and damping)."""
    return torque_lag(reg.bandwidth, reg.order, reg.damping)


def torque_path(reg: TorqueRegulator, delay: str = "pade") -> control.StateSpace:
    """Torque reference -> applied torque: Pade delay (or none) then the lag.

    ``delay="pade"`` uses the configured order; ``"none"`` leaves the delay
    out (for exact-delay frequency responses, multiply by exp(-jw Td)).
    States: the Pade states ``pade1..n`` first, then the lag's (``tau_a`` last).
    """
    lag = regulator_lag(reg)
    if delay == "none" or reg.delay == 0.0:
        return lag
    if delay != "pade":
        raise ValueError(f"delay must be 'pade' or 'none', not {delay!r}")
    pd = pade_delay(reg.delay, reg.pade_order)
    n = pd.nstates
    m = lag.nstates
    a = np.block(
        [
            [pd.A, np.zeros((n, m))],
            [lag.B @ pd.C, lag.A],
        ]
    )
    b = np.vstack([pd.B, lag.B @ pd.D])
    c = np.hstack([np.zeros((1, n)), lag.C])
    states = [f"pade{i + 1}" for i in range(n)] + list(lag.state_labels)
    return control.ss(a, b, c, [[0.0]], inputs=["tau_ref"], outputs=["tau_a"], states=states)
