"""The curves the sheet draws of the closed loops, computed once by the design stage.

* successive root loci (REC loop gain, inner speed gain, outer speed gain),
  Pade model as the thesis' loci, from the same loop assembly the vetting
  uses (:func:`recgen.design.loop_plant.stage_matrices`), so the loci end exactly
  on the vetted closed-loop poles;
* closed-loop torque reference -> shaft torque, every loop closed, exact
  delay (what a ripple torque sees), and the open plant beside it.

The sheet only draws these (:mod:`recgen.sheet.figures`): it does not
assemble loop models itself.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from recgen.core.drive import Drive
from recgen.core.filters import ContinuousFilter
from recgen.design.delay_budget import loop_regulator
from recgen.design.loop_plant import pade_closed, plant_model, stage_matrices
from recgen.design.ltr import jw
from recgen.models.speed_regulator import speed_gains

if TYPE_CHECKING:
    from recgen.design.loop_vetting import LoopResult

__all__ = [
    "LocusBranch",
    "RootLoci",
    "TorqueResponses",
    "root_loci",
    "torque_response",
    "torque_responses",
]


@dataclass(frozen=True)
class LocusBranch:
    """One gain raised from 0 to its design value: the closed-loop poles along the way."""

    label: str
    track: NDArray[np.complex128]  # (gains, poles), each column one continuous branch
    end: NDArray[np.complex128]  # closed-loop poles at the design gain


@dataclass(frozen=True)
class RootLoci:
    """Successive root loci of one compensation at the configured speed-loop rates."""

    compensation: str  # "none", "rec" or "notch"
    inner_rad_s: float
    outer_rad_s: float
    pade_order: int
    branches: tuple[LocusBranch, ...]


@dataclass(frozen=True)
class TorqueResponses:
    """Torque reference -> shaft torque on a frequency grid, per compensation."""

    w: NDArray[np.float64]  # rad/s
    plant_open: NDArray[np.complex128]  # the plant alone, loops open
    closed: Mapping[str, NDArray[np.complex128]] = field(
        default_factory=dict
    )  # compensation -> response
    inner_rad_s: float = 0.0
    outer_rad_s: float = 0.0


def torque_response(
    drive: Drive,
    loops: Sequence[LoopResult],
    filters: Mapping[str, ContinuousFilter],
    w: NDArray[np.float64],
) -> dict[str, NDArray[np.complex128]]:
    """Torque reference -> shaft torque of each loop, all loops closed, exact delay.

    ``T = G_tau D / (1 - R G_tau D + N K3 (1 + C_o) G_w D)`` with D = exp(-jwTd),
    R the REC (correction added to the torque reference), N the notch at the
    inner regulator output and C_o the outer regulator's feedback path.
    """
    plant = plant_model(drive.mechanics, loop_regulator(drive))
    g_tau, g_w = plant.response(w)
    dly = np.exp(-1j * w * plant.delay)
    s = jw(w)
    out: dict[str, NDArray[np.complex128]] = {}
    for loop in loops:
        reg = dataclasses.replace(
            drive.speed_regulator, inner=loop.inner_rad_s, outer=loop.outer_rad_s
        )
        gains = speed_gains(reg, drive.mechanics.total_inertia, loop.inner_derate)
        c_o = gains.k1 * (1.0 / s + gains.k2) if gains.kind == "conventional" else gains.k1 / s
        r = filters["rec"].frequency_response(w) if loop.compensation == "rec" else 0.0
        n = filters["notch"].frequency_response(w) if loop.compensation == "notch" else 1.0
        den = 1.0 - r * g_tau * dly + n * gains.k3 * (1.0 + c_o) * g_w * dly
        out[loop.compensation] = g_tau * dly / den
    return out


def torque_responses(
    drive: Drive, loops: Sequence[LoopResult], filters: Mapping[str, ContinuousFilter]
) -> TorqueResponses:
    """:func:`torque_response` of ``loops`` from 0.05 to 4 times the resonance, and the plant."""
    w0 = drive.mechanics.resonance
    w = np.geomspace(0.05 * w0, 4.0 * w0, 800)
    plant_open, _ = plant_model(drive.mechanics, loop_regulator(drive)).response(w)
    loop0 = loops[0]
    closed = torque_response(drive, loops, filters, w)
    return TorqueResponses(w, plant_open, closed, loop0.inner_rad_s, loop0.outer_rad_s)


def root_loci(
    drive: Drive,
    filt: ContinuousFilter | None,
    derate: float = 1.0,
    compensation: str = "rec",
    n: int = 120,
) -> RootLoci:
    """Successive root loci: compensator gain, then inner, then outer speed gain (Pade)."""
    plant = plant_model(drive.mechanics, loop_regulator(drive))
    gains = speed_gains(drive.speed_regulator, drive.mechanics.total_inertia, derate)
    ss = None if filt is None else filt.state_space()
    rec = ss if compensation == "rec" else None
    notch = ss if compensation == "notch" else None
    ks = np.concatenate([[0.0], np.geomspace(1e-3, 1.0, n - 1)])

    def poles(
        stage: str, g_rec: float = 1.0, g3: float = 1.0, g1: float = 1.0
    ) -> NDArray[np.complex128]:
        r = None if rec is None else (rec[0], rec[1], rec[2] * g_rec, rec[3] * g_rec)
        gg = dataclasses.replace(gains, k3=gains.k3 * g3, k1=gains.k1 * g1)
        m = stage_matrices(plant, r, notch, gg, stage)
        ev = np.linalg.eigvals(pade_closed(m, plant.delay, plant.pade_order))
        # sort_complex returns complex128 (real input too); the stubs say it may not
        return np.asarray(np.sort_complex(ev), dtype=np.complex128)

    def branch(
        label: str, fn: Callable[[float], NDArray[np.complex128]], stage: str
    ) -> LocusBranch:
        return LocusBranch(label, _tracked([fn(k) for k in ks]), poles(stage))

    branches: list[LocusBranch] = []
    if rec is not None:
        branches.append(branch("1: REC loop gain 0 -> 1", lambda k: poles("rec", g_rec=k), "rec"))
    branches.append(branch("2: inner speed gain 0 -> K3", lambda k: poles("inner", g3=k), "inner"))
    branches.append(branch("3: outer speed gain 0 -> K1", lambda k: poles("outer", g1=k), "outer"))
    reg = drive.speed_regulator
    return RootLoci(compensation, reg.inner, reg.outer, plant.pade_order, tuple(branches))


def _tracked(rows: Sequence[NDArray[np.complex128]]) -> NDArray[np.complex128]:
    """Order each row's roots to continue the previous row's (nearest neighbour)."""
    out = [np.asarray(rows[0], dtype=complex)]
    for row in rows[1:]:
        prev = out[-1]
        left = list(np.asarray(row, dtype=complex))
        cur = np.empty_like(prev)
        for j, p in enumerate(prev):
            k = int(np.argmin([abs(x - p) for x in left]))
            cur[j] = left.pop(k)
        out.append(cur)
    track: NDArray[np.complex128] = np.array(out)
    return track


def design_curves(
    drive: Drive,
    rec: ContinuousFilter,
    rec_derate: float,
    notch: ContinuousFilter,
    loops: Sequence[LoopResult],
) -> tuple[tuple[RootLoci, ...], TorqueResponses | None]:
    """Root loci (none, REC, notch) and the torque responses of the configured loops."""
    configured = [r for r in loops if r.configured and r.plant == "two-inertia"]
    filters = {"rec": rec, "notch": notch}
    torque = torque_responses(drive, configured, filters) if configured else None
    loci = (
        root_loci(drive, None, 1.0, "none"),
        root_loci(drive, rec, rec_derate, "rec"),
        root_loci(drive, notch, 1.0, "notch"),
    )
    return loci, torque
