"""Torque regulator: first-order lag Tr/(s+Tr) behind the Pade-modelled delay."""

from __future__ import annotations

import control
import numpy as np

from recgen.drive import TorqueRegulator
from recgen.models.pade import pade_delay

__all__ = ["torque_lag", "torque_path"]


def torque_lag(bandwidth: float) -> control.StateSpace:
    """Tr/(s+Tr); state ``tau_a`` is the applied (air-gap) torque."""
    return control.ss(
        [[-bandwidth]],
        [[bandwidth]],
        [[1.0]],
        [[0.0]],
        inputs=["tau_ref"],
        outputs=["tau_a"],
        states=["tau_a"],
    )


def torque_path(reg: TorqueRegulator, delay: str = "pade") -> control.StateSpace:
    """Torque reference -> applied torque: Pade delay (or none) then the lag.

    ``delay="pade"`` uses the configured order; ``"none"`` leaves the delay
    out (for exact-delay frequency responses, multiply by exp(-jw Td)).
    States: the Pade states ``pade1..n`` first, then ``tau_a``.
    """
    lag = torque_lag(reg.bandwidth)
    if delay == "none" or reg.delay == 0.0:
        return lag
    if delay != "pade":
        raise ValueError(f"delay must be 'pade' or 'none', not {delay!r}")
    pd = pade_delay(reg.delay, reg.pade_order)
    n = pd.nstates
    a = np.block(
        [
            [pd.A, np.zeros((n, 1))],
            [lag.B @ pd.C, lag.A],
        ]
    )
    b = np.vstack([pd.B, lag.B @ pd.D])
    c = np.hstack([np.zeros((1, n)), lag.C])
    states = [f"pade{i + 1}" for i in range(n)] + ["tau_a"]
    return control.ss(a, b, c, [[0.0]], inputs=["tau_ref"], outputs=["tau_a"], states=states)
