"""The composed drive plant: torque path (delay, lag) into the mechanics.

Two forms: :func:`drive_plant` (full, with the rigid-body mode and the load
torque input, for loop vetting) and :func:`rec_design_plant` (shaft-torque
output, rigid-body mode dropped, for the LQR/LQE design).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
from numpy.typing import NDArray

from recgen.core.drive import Drive, TorqueRegulator, TwoInertia
from recgen.models.torque_regulator import torque_path
from recgen.models.twoinertia import two_inertia_full, two_inertia_rec_form

__all__ = ["RecDesignPlant", "drive_plant", "rec_design_plant", "cascade"]


def cascade(first: control.StateSpace, second: control.StateSpace) -> control.StateSpace:
    """``second`` after ``first`` (first output 0 -> second input 0), states kept in order.

    Extra inputs of ``second`` become extra inputs of the result (after the
    first's input); all outputs of ``second`` are kept. Unlike
    ``control.series`` this keeps the state order and names predictable.
    """
    n1, n2 = first.nstates, second.nstates
    b2_drive = second.B[:, :1]
    b2_rest = second.B[:, 1:]
    a = np.block([[first.A, np.zeros((n1, n2))], [b2_drive @ first.C[:1, :], second.A]])
    b = np.block(
        [
            [first.B[:, :1], np.zeros((n1, b2_rest.shape[1]))],
            [b2_drive @ first.D[:1, :1], b2_rest],
        ]
    )
    c = np.hstack([second.D[:, :1] @ first.C[:1, :], second.C])
    d = np.hstack([second.D[:, :1] @ first.D[:1, :1], second.D[:, 1:]])
    inputs = [first.input_labels[0], *second.input_labels[1:]]
    states = [*first.state_labels, *second.state_labels]
    return control.ss(a, b, c, d, inputs=inputs, outputs=second.output_labels, states=states)


def drive_plant(mech: TwoInertia, reg: TorqueRegulator, delay: str = "pade") -> control.StateSpace:
    """Full plant: inputs ``[tau_ref, tau_load]``, outputs ``[tau_s, w_motor, w_load]``.

    ``delay="none"`` drops the delay (multiply by exp(-jw Td) for the exact
    delay in frequency responses).
    """
    return cascade(torque_path(reg, delay), two_inertia_full(mech))


@dataclass(frozen=True)
class RecDesignPlant:
    """The REC design model and where its states are.

    ``system``: input ``tau_ref``, output ``tau_s``; states are the Pade states
    (``pade1..n``), ``tau_a`` (regulator output), ``dw`` (w1 - w2) and
    ``tau_k`` (K dtheta). ``velocity_state`` is the index of ``dw``, the only
    state the LQR penalises.
    """

    system: control.StateSpace
    velocity_state: int
    pade_states: tuple[int, ...]

    @property
    def matrices(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(A, B, C)`` of :attr:`system` as float arrays (python-control's are untyped)."""
        s = self.system
        return (
            np.asarray(s.A, dtype=float),
            np.asarray(s.B, dtype=float),
            np.asarray(s.C, dtype=float),
        )


def rec_design_plant(
    drive: Drive, delay: str = "pade", reg: TorqueRegulator | None = None
) -> RecDesignPlant:
    """Pade -> torque lag -> two-inertia (shaft-torque output), for LQR/LQE.

    ``reg`` is the torque path of the design model (default the drive's own);
    the REC design passes it at the design delay
    (:func:`recgen.design.delay_budget.design_regulator`).
    """
    system = cascade(
        torque_path(drive.torque_regulator if reg is None else reg, delay),
        two_inertia_rec_form(drive.mechanics),
    )
    labels = list(system.state_labels)
    pade = tuple(i for i, name in enumerate(labels) if name.startswith("pade"))
    return RecDesignPlant(system=system, velocity_state=labels.index("dw"), pade_states=pade)
