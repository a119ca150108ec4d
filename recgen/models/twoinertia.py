"""Two-inertia mechanics (domain brief, thesis 3.1.1): motor J1, load J2, shaft K, L."""

from __future__ import annotations

import control
import numpy as np

from recgen.core.drive import TwoInertia

__all__ = ["two_inertia_full", "two_inertia_rec_form"]


def two_inertia_full(mech: TwoInertia) -> control.StateSpace:
    """Full model with the rigid-body mode.

    States ``[dtheta, w1, w2]``; inputs ``[tau_a, tau_load]``; outputs
    ``[tau_s, w1, w2]`` (shaft torque, motor speed, load speed).
    """
    j1, j2, k, l = mech.motor_inertia, mech.load_inertia, mech.stiffness, mech.damping
    a = np.array(
        [
            [0.0, 1.0, -1.0],
            [-k / j1, -l / j1, l / j1],
            [k / j2, l / j2, -l / j2],
        ]
    )
    b = np.array([[0.0, 0.0], [1.0 / j1, 0.0], [0.0, -1.0 / j2]])
    c = np.array([[k, l, -l], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    d = np.zeros((3, 2))
    return control.ss(
        a,
        b,
        c,
        d,
        inputs=["tau_a", "tau_load"],
        outputs=["tau_s", "w_motor", "w_load"],
        states=["dtheta", "w1", "w2"],
    )


def two_inertia_rec_form(mech: TwoInertia) -> control.StateSpace:
    """REC design form without the rigid-body mode (applied torque -> shaft torque).

    States ``[dw, tau_k]`` with ``dw = w1 - w2`` and ``tau_k = K dtheta``;
    output ``tau_s = tau_k + L dw``. The rigid-body mode is unobservable from
    shaft torque, so dropping it loses nothing the REC can see.
    """
    j1, j2, k, l = mech.motor_inertia, mech.load_inertia, mech.stiffness, mech.damping
    inv = 1.0 / j1 + 1.0 / j2
    a = np.array([[-l * inv, -inv], [k, 0.0]])
    b = np.array([[1.0 / j1], [0.0]])
    c = np.array([[l, 1.0]])
    return control.ss(a, b, c, [[0.0]], inputs=["tau_a"], outputs=["tau_s"], states=["dw", "tau_k"])
