"""Loop vetting by successive closure (thesis 8.1): REC loop, inner, then outer speed loop.

Each compensation ("none", "rec", "notch") is closed stage by stage on a
plant (:mod:`recgen.design.loop_plant`): the Pade model gives the
closed-loop poles, stability and the resonant damping; the exact delay
(:mod:`recgen.design.delay_margins`) gives the right-half-plane root count and
the margins of each loop. Where the two disagree (Pade stable, exact
unstable) or the exact margins are small, the loop is flagged
(:class:`LoopResult`).

The drive's loops are closed through the continuous loops' delay of
:mod:`recgen.design.delay_budget` (``loop_delay_s``: the plant delay plus
the hold's half sample, one delay on the whole torque reference); the
sampled check (:mod:`recgen.design.sampled`) closes them through the plant
delay with the hold exact.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.typing import NDArray

from recgen.core.drive import Drive, SpeedRegulator
from recgen.core.filters import ContinuousFilter
from recgen.design.delay_budget import loop_regulator
from recgen.design.delay_margins import LoopGain, Margins, loop_margins, rhp_roots_exact_delay
from recgen.design.loop_plant import (
    Plant,
    Realisation,
    _pade_response,
    _sort_poles,
    plant_model,
    stage_matrices,
    stage_poles,
)
from recgen.design.ltr import jw
from recgen.models.speed_regulator import SpeedGains, speed_gains

__all__ = [
    "MARGINAL_GAIN_DB",
    "MARGINAL_PHASE_DEG",
    "MARGINAL_MODULUS",
    "ResonantPair",
    "Peak",
    "Stage",
    "LoopResult",
    "rigid_body_target",
    "BANDWIDTH_GAIN",
    "speed_bandwidth",
    "first_antiresonance",
    "vet_loop",
    "vet_drive",
    "vet_multimass",
    "regulator_rates",
]

#: Exact-delay gain margin (dB) under which a stable loop is called marginal.
MARGINAL_GAIN_DB = 2.0
#: Exact-delay phase margin (deg) under which a stable loop is called marginal.
MARGINAL_PHASE_DEG = 10.0
#: Exact-delay modulus margin min |1 + L| under which a stable loop is called marginal.
MARGINAL_MODULUS = 0.2


@dataclass(frozen=True)
class ResonantPair:
    """A complex closed-loop pair in the resonant band: natural frequency and damping."""

    frequency_rad_s: float
    damping: float
    pole: complex

    def to_dict(self) -> dict[str, Any]:
        """[re, im] for the pole."""
        return {
            "frequency_rad_s": self.frequency_rad_s,
            "damping": self.damping,
            "pole": [self.pole.real, self.pole.imag],
        }


@dataclass(frozen=True)
class Peak:
    """Largest gain of a closed-loop response over the resonant band."""

    frequency_rad_s: float
    gain_db: float

    def to_dict(self) -> dict[str, Any]:
        """Plain numbers for design.json."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Stage:
    """One step of the successive closure: "rec", "inner" or "outer"."""

    name: str
    closed_loop_poles: tuple[complex, ...]
    stable: bool
    stable_exact_delay: bool
    unstable_roots_exact_delay: int
    margins: Margins | None  # None when not computed (robustness sweeps)

    def to_dict(self) -> dict[str, Any]:
        """[re, im] poles, margins as numbers."""
        return {
            "name": self.name,
            "closed_loop_poles": [[p.real, p.imag] for p in self.closed_loop_poles],
            "stable": self.stable,
            "stable_exact_delay": self.stable_exact_delay,
            "unstable_roots_exact_delay": self.unstable_roots_exact_delay,
            "margins": None if self.margins is None else self.margins.to_dict(),
        }


@dataclass(frozen=True)
class LoopResult:
    """Vetting of one compensation on one plant at one pair of speed-loop rates."""

    compensation: str  # "none" | "rec" | "notch"
    plant: str
    inner_rad_s: float
    outer_rad_s: float
    inner_derate: float
    stages: tuple[Stage, ...]
    resonant_band_rad_s: tuple[float, float]
    resonant_pairs: tuple[ResonantPair, ...]
    rigid_body_pole_rad_s: float | None
    rigid_body_target_rad_s: float
    torque_response_peak: Peak | None  # None when not computed (robustness sweeps)
    speed_response_peak: Peak | None
    torque_response_peak_exact_delay: Peak | None
    speed_response_peak_exact_delay: Peak | None
    configured: bool = True
    notes: tuple[str, ...] = field(default=())
    #: -3 dB frequency of speed reference -> motor speed, all loops closed, exact delay
    speed_bandwidth_rad_s: float | None = None
    #: first anti-resonance of the plant (torque -> motor speed zeros), rad/s
    antiresonance_rad_s: float | None = None

    @property
    def bandwidth_over_antiresonance(self) -> float | None:
        """The autotuners' figure of merit: speed-loop bandwidth over the first anti-resonance."""
        if self.speed_bandwidth_rad_s is None or not self.antiresonance_rad_s:
            return None
        return self.speed_bandwidth_rad_s / self.antiresonance_rad_s

    @property
    def final(self) -> Stage:
        """The last closure stage: all loops closed."""
        return self.stages[-1]

    @property
    def closed_loop_poles(self) -> tuple[complex, ...]:
        return self.final.closed_loop_poles

    @property
    def stable(self) -> bool:
        """Stable in the Pade model (every stage: a loop unstable inside is unusable)."""
        return all(s.stable for s in self.stages)

    @property
    def stable_exact_delay(self) -> bool:
        """Stable with the exact delay at every stage."""
        return all(s.stable_exact_delay for s in self.stages)

    @property
    def min_resonant_damping(self) -> float | None:
        return min((p.damping for p in self.resonant_pairs), default=None)

    @property
    def marginal(self) -> bool:
        """Exact-delay stable, but with a margin under the thresholds in some loop."""
        if not self.stable_exact_delay:
            return False
        for s in self.stages:
            m = s.margins
            if m is None:
                continue
            if m.gain_margin_db is not None and abs(m.gain_margin_db) < MARGINAL_GAIN_DB:
                return True
            if m.phase_margin_deg is not None and m.phase_margin_deg < MARGINAL_PHASE_DEG:
                return True
            if m.modulus_margin < MARGINAL_MODULUS:
                return True
        return False

    @property
    def verdict(self) -> str:
        """One word: "stable", "marginal", "pade-only" (exact delay unstable), "unstable"."""
        if not self.stable:
            return "unstable"
        if not self.stable_exact_delay:
            return "pade-only"
        return "marginal" if self.marginal else "stable"

    def verdict_line(self) -> str:
        """A readable one-line verdict."""
        z = self.min_resonant_damping
        damp = "no resonant pair" if z is None else f"min resonant damping {z:.3f}"
        rb = self.rigid_body_pole_rad_s
        rbs = "none" if rb is None else f"{rb:.2f} rad/s"
        text = {
            "stable": "stable (Pade and exact delay)",
            "marginal": "MARGINAL: stable, but exact-delay margins are small",
            "pade-only": "UNSTABLE WITH THE EXACT DELAY (stable only in the Pade model)",
            "unstable": "UNSTABLE",
        }[self.verdict]
        return (
            f"{self.compensation:5s} {self.plant} {self.inner_rad_s:g}/{self.outer_rad_s:g}: "
            f"{text}; {damp}; rigid-body pole {rbs} (target {self.rigid_body_target_rad_s:g})"
        )

    def to_dict(self) -> dict[str, Any]:
        """The loop entry of design.json (complex as [re, im], rad/s)."""
        return {
            "compensation": self.compensation,
            "plant": self.plant,
            "configured": self.configured,
            "inner_rad_s": self.inner_rad_s,
            "outer_rad_s": self.outer_rad_s,
            "inner_derate": self.inner_derate,
            "stable": self.stable,
            "stable_exact_delay": self.stable_exact_delay,
            "marginal": self.marginal,
            "verdict": self.verdict,
            "closed_loop_poles": [[p.real, p.imag] for p in self.closed_loop_poles],
            "resonant_band_rad_s": list(self.resonant_band_rad_s),
            "resonant_pairs": [p.to_dict() for p in self.resonant_pairs],
            "min_resonant_damping": self.min_resonant_damping,
            "rigid_body_pole_rad_s": self.rigid_body_pole_rad_s,
            "rigid_body_target_rad_s": self.rigid_body_target_rad_s,
            "torque_response_peak": _opt(self.torque_response_peak),
            "speed_response_peak": _opt(self.speed_response_peak),
            "torque_response_peak_exact_delay": _opt(self.torque_response_peak_exact_delay),
            "speed_response_peak_exact_delay": _opt(self.speed_response_peak_exact_delay),
            "stages": [s.to_dict() for s in self.stages],
            "speed_bandwidth_rad_s": self.speed_bandwidth_rad_s,
            "antiresonance_rad_s": self.antiresonance_rad_s,
            "bandwidth_over_antiresonance": self.bandwidth_over_antiresonance,
            "notes": list(self.notes),
        }


def _opt(value: Peak | None) -> dict[str, Any] | None:
    return None if value is None else value.to_dict()


def rigid_body_target(reg: SpeedRegulator) -> float:
    """Where the speed design puts the rigid-body (speed) pole, rad/s.

    Conventional: the outer rate (the outer lead cancels the inner pole).
    Work-torque: the closed-loop rate wc (a double pole, one cancelled).
    """
    if reg.kind == "work_torque":
        return reg.closed_loop if reg.closed_loop is not None else 2.0 * reg.outer
    return reg.outer


def _rigid_body_pole(poles: tuple[complex, ...], target: float, upper: float) -> float | None:
    """The real closed-loop pole nearest (log scale) to the design's rigid-body pole.

    Only real poles below the resonant band's lower edge are candidates; the
    rigid-body mode is the one the speed design places, so it is identified by
    proximity to where that design put it. None when there is no such pole.
    """
    cands = [-p.real for p in poles if p.imag == 0.0 and -p.real > 0.0 and -p.real < upper]
    if not cands:
        return None
    return float(min(cands, key=lambda x: abs(math.log(x / target))))


def vet_loop(
    plant: Plant,
    reg: SpeedRegulator,
    total_inertia: float,
    open_loop_resonance: float,
    compensation: str = "none",
    filt: ContinuousFilter | None = None,
    derate: float = 1.0,
    configured: bool = True,
    margin_stages: tuple[str, ...] = ("rec", "inner", "outer"),
    responses: bool = True,
) -> LoopResult:
    """Successive closure of one compensation on one plant at the regulator's rates.

    ``filt`` is the REC (``compensation="rec"``: shaft torque -> correction
    added to the torque reference, output gain included) or the notch
    (``"notch"``: at the inner speed regulator output). ``derate`` multiplies
    the inner gain K3.
    """
    _check_compensation(compensation, filt)
    gains = speed_gains(reg, total_inertia, derate)
    blocks = _Blocks.of(plant, filt, compensation, gains, total_inertia)
    band = _resonant_band(reg, open_loop_resonance)
    margin_range = _margin_range(reg, open_loop_resonance, plant.delay)
    stages, notes = _close_successively(blocks, margin_stages, margin_range)
    peaks = _response_peaks(blocks, band) if responses else (None, None, None, None)
    if stages[-1].stable and not stages[-1].stable_exact_delay:
        notes.append("stable in the Pade model but unstable with the exact delay")
    bandwidth = None
    if responses and all(s.stable_exact_delay for s in stages):
        bandwidth = speed_bandwidth(blocks, reg.outer, margin_range[1])
        if bandwidth is None:
            notes.append("speed reference -> speed stays above -3 dB: no bandwidth found")
    final = stages[-1].closed_loop_poles
    target = rigid_body_target(reg)
    return LoopResult(
        compensation=compensation,
        plant=plant.label,
        inner_rad_s=float(reg.inner),
        outer_rad_s=float(reg.outer),
        inner_derate=float(derate),
        stages=stages,
        resonant_band_rad_s=band,
        resonant_pairs=_resonant_pairs(final, band),
        rigid_body_pole_rad_s=_rigid_body_pole(final, target, band[0]),
        rigid_body_target_rad_s=float(target),
        torque_response_peak=peaks[0],
        speed_response_peak=peaks[1],
        torque_response_peak_exact_delay=peaks[2],
        speed_response_peak_exact_delay=peaks[3],
        configured=configured,
        notes=tuple(notes),
        speed_bandwidth_rad_s=bandwidth,
        antiresonance_rad_s=first_antiresonance(plant) if responses else None,
    )


#: |speed / speed reference| at the bandwidth: -3.01 dB (half power).
BANDWIDTH_GAIN = 1.0 / math.sqrt(2.0)


def speed_bandwidth(blocks: _Blocks, outer: float, w_max: float) -> float | None:
    """-3 dB frequency of the closed speed loop, speed reference -> motor speed, rad/s.

    All loops closed, the delay exact. The response is 1 at DC (integral
    action); the bandwidth is the lowest frequency where its magnitude falls
    through ``1/sqrt(2)`` (a resonant peak above 0 dB before it does not
    count as the edge), refined by Brent's method. None when it never does
    up to ``w_max``.
    """
    w = np.geomspace(1e-3 * outer, w_max, 4000)

    def gain(ww: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.abs(blocks.closed_loop(ww, True)[1])

    below = np.nonzero(gain(w) < BANDWIDTH_GAIN)[0]
    if below.size == 0 or below[0] == 0:
        return None
    i = int(below[0])
    return float(
        scipy.optimize.brentq(
            lambda x: float(gain(np.array([x]))[0]) - BANDWIDTH_GAIN, w[i - 1], w[i], rtol=1e-12
        )
    )


def first_antiresonance(plant: Plant) -> float | None:
    """The lowest complex zero of torque -> motor speed (the first anti-resonance), rad/s.

    The invariant zeros of ``(a, b, c_w, 0)`` as the finite generalised
    eigenvalues of ``[[a, b], [c_w, 0]]`` against ``diag(I, 0)``; for a
    two-inertia drive ``sqrt(K / J2)``.
    """
    n = plant.a.shape[0]
    m = np.zeros((n + 1, n + 1))
    m[:n, :n] = plant.a
    m[:n, n] = plant.b
    m[n, :n] = plant.c_w
    e = np.zeros((n + 1, n + 1))
    e[:n, :n] = np.eye(n)
    z = scipy.linalg.eigvals(m, e)
    z = z[np.isfinite(z)]
    z = z[(z.imag > 1e-9 * np.abs(z)) & (np.abs(z) < 1e9)]
    return float(np.min(np.abs(z))) if z.size else None


def _check_compensation(compensation: str, filt: ContinuousFilter | None) -> None:
    """Refuse an unknown compensation, or a filter that does not match it (a caller's bug)."""
    if compensation not in ("none", "rec", "notch"):
        raise ValueError(f"compensation must be none, rec or notch, not {compensation!r}")
    if (compensation == "none") != (filt is None):
        raise ValueError("a filter is needed for rec/notch and refused for none")


#: block responses on a grid: plant torque and speed (delay included), REC, notch, outer
#: regulator, its reference path and the feedforward (0.0 when there is none)
_Responses = tuple[
    NDArray[np.complex128],
    NDArray[np.complex128],
    NDArray[np.complex128],
    NDArray[np.complex128],
    NDArray[np.complex128],
    NDArray[np.complex128],
    NDArray[np.complex128] | float,
]
#: torque and speed response peaks, Pade model then exact delay
_Peaks = tuple[Peak, Peak, Peak, Peak]


@dataclass(frozen=True, eq=False)
class _Blocks:
    """The blocks of one loop (plant, delay, filter, speed regulator), for its responses."""

    plant: Plant
    gains: SpeedGains
    total_inertia: float
    filt: ContinuousFilter | None
    rec: Realisation | None  # the filter's realisation when it is the REC, else None
    notch: Realisation | None  # the filter's realisation when it is the notch, else None

    @classmethod
    def of(
        cls,
        plant: Plant,
        filt: ContinuousFilter | None,
        compensation: str,
        gains: SpeedGains,
        total_inertia: float,
    ) -> _Blocks:
        """Realise the filter once and put it where ``compensation`` says it acts."""
        ss = None if filt is None else filt.state_space()
        rec = ss if compensation == "rec" else None
        notch = ss if compensation == "notch" else None
        return cls(plant, gains, total_inertia, filt, rec, notch)

    @property
    def stage_names(self) -> tuple[str, ...]:
        """The closure order: the REC loop first (when there is a REC), then inner, outer."""
        return (("rec",) if self.rec is not None else ()) + ("inner", "outer")

    def responses(self, w: NDArray[np.float64], exact: bool) -> _Responses:
        """Block responses at ``w``: plant (delay included), REC, notch, regulator, feedforward.

        ``exact`` takes the delay as ``exp(-jw Td)``, else as its Pade model.
        """
        plant, gains = self.plant, self.gains
        td, order = plant.delay, plant.pade_order
        g_tau, g_w = plant.response(w)
        dly = np.exp(-1j * w * td) if exact else _pade_response(w, td, order)
        h = None if self.filt is None else self.filt.frequency_response(w)
        # rec or notch is set only with a filter: h is then a response
        r = h if h is not None and self.rec is not None else np.zeros_like(w, dtype=complex)
        nn = h if h is not None and self.notch is not None else np.ones_like(w, dtype=complex)
        s = jw(w)
        if gains.kind == "conventional":
            c_o = gains.k1 * (1.0 / s + gains.k2)
            c_ref = c_o
        else:
            c_o = gains.k1 / s
            c_ref = c_o + gains.k2
        ff: NDArray[np.complex128] | float = 0.0
        if gains.feedforward is not None:
            ff = self.total_inertia * gains.feedforward * s / (s + gains.feedforward)
        return g_tau * dly, g_w * dly, r, nn, c_o, c_ref, ff

    def loop_gain(self, stage: str) -> LoopGain:
        """The exact-delay loop gain of ``stage`` as a function of w (for its margins)."""
        return {"rec": self._rec_loop, "inner": self._inner_loop, "outer": self._outer_loop}[stage]

    def _rec_loop(self, w: NDArray[np.float64]) -> NDArray[np.complex128]:
        """REC loop alone (speed loops open): -R G_tau."""
        gt, _, r, *_ = self.responses(w, True)
        return -r * gt

    def _inner_loop(self, w: NDArray[np.float64]) -> NDArray[np.complex128]:
        """Inner speed loop around the closed REC loop: K3 N G_w / (1 - R G_tau)."""
        gt, gw, r, nn, *_ = self.responses(w, True)
        return self.gains.k3 * nn * gw / (1.0 - r * gt)

    def _outer_loop(self, w: NDArray[np.float64]) -> NDArray[np.complex128]:
        """Outer speed loop around the closed inner loop: C_o L_i / (1 + L_i)."""
        li = self._inner_loop(w)
        c_o = self.responses(w, True)[4]
        return c_o * li / (1.0 + li)

    def closed_loop(
        self, w: NDArray[np.float64], exact: bool
    ) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
        """All loops closed: torque reference -> shaft torque, speed reference -> speed."""
        gt, gw, r, nn, c_o, c_ref, ff = self.responses(w, exact)
        k3 = self.gains.k3
        delta = 1.0 - r * gt + k3 * nn * (1.0 + c_o) * gw
        return gt / delta, gw * (k3 * nn * c_ref + ff) / delta


def _resonant_band(reg: SpeedRegulator, open_loop_resonance: float) -> tuple[float, float]:
    """Where resonant pairs are looked for: above the speed loop, up to 3 x the resonance."""
    return 2.0 * reg.outer, 3.0 * open_loop_resonance


def _margin_range(
    reg: SpeedRegulator, open_loop_resonance: float, delay: float
) -> tuple[float, float]:
    """Frequency range of the margin search: wide enough for every crossing of each loop."""
    w0 = open_loop_resonance
    w_lo = min(0.01 * reg.outer, 0.01 * w0)
    w_hi = max(100.0 * w0, 20.0 / delay if delay > 0 else 0.0, 1e4)
    return w_lo, w_hi


def _close_successively(
    blocks: _Blocks, margin_stages: tuple[str, ...], margin_range: tuple[float, float]
) -> tuple[tuple[Stage, ...], list[str]]:
    """Close REC loop, inner, outer in turn (thesis 8.1): a loop unstable inside is unusable."""
    stages: list[Stage] = []
    notes: list[str] = []
    for name in blocks.stage_names:
        stage, free = _close_stage(blocks, name, name in margin_stages, margin_range)
        if free:
            notes.append("REC stage: the free rigid-body pole at s = 0 is left out")
        stages.append(stage)
    return tuple(stages), notes


def _close_stage(
    blocks: _Blocks, name: str, with_margins: bool, margin_range: tuple[float, float]
) -> tuple[Stage, int]:
    """One closure stage: Pade poles, exact-delay root count and margins; and free poles."""
    plant = blocks.plant
    cut = stage_matrices(plant, blocks.rec, blocks.notch, blocks.gains, name)
    ev, free = stage_poles(cut, plant, name)
    poles = _sort_poles(ev)
    z = rhp_roots_exact_delay(cut.a, cut.b_ud, cut.c_v, plant.delay, origin_roots=free)
    margins = loop_margins(blocks.loop_gain(name), *margin_range) if with_margins else None
    stage = Stage(
        name=name,
        closed_loop_poles=poles,
        stable=bool(all(p.real < 0.0 for p in poles)),
        stable_exact_delay=z == 0,
        unstable_roots_exact_delay=z,
        margins=margins,
    )
    return stage, free


def _resonant_pairs(
    poles: tuple[complex, ...], band: tuple[float, float]
) -> tuple[ResonantPair, ...]:
    """The complex closed-loop pairs in the resonant band: what the compensation damps."""
    lo, hi = band
    return tuple(
        ResonantPair(float(abs(p)), float(-p.real / abs(p)), p)
        for p in poles
        if p.imag > 0.0 and lo <= abs(p) <= hi
    )


def _response_peaks(blocks: _Blocks, band: tuple[float, float]) -> _Peaks:
    """Torque and speed response peaks in the band: Pade model, then exact delay."""
    w = np.geomspace(band[0], band[1], 4000)
    pade_tau, pade_w = blocks.closed_loop(w, False)
    exact_tau, exact_w = blocks.closed_loop(w, True)
    return _peak(w, pade_tau), _peak(w, pade_w), _peak(w, exact_tau), _peak(w, exact_w)


def _peak(w: NDArray[np.float64], h: NDArray[np.complex128]) -> Peak:
    """The resonant peak of ``h``: its largest interior local maximum.

    The band's edges count only when the response has none (e.g. a monotonic
    roll-off): a peak at an edge is the neighbouring loop, not the resonance.
    """
    mag = np.abs(h)
    interior = np.nonzero((mag[1:-1] > mag[:-2]) & (mag[1:-1] >= mag[2:]))[0] + 1
    i = int(interior[np.argmax(mag[interior])]) if interior.size else int(np.argmax(mag))
    return Peak(float(w[i]), float(20.0 * np.log10(mag[i])))


def regulator_rates(reg: SpeedRegulator) -> list[tuple[SpeedRegulator, bool]]:
    """The configured regulator, then one per ``other_rates`` entry (configured=False)."""
    out = [(reg, True)]
    for inner, outer in reg.other_rates:
        if reg.kind == "work_torque":
            other = dataclasses.replace(reg, inner=inner, outer=outer, closed_loop=None)
        else:
            other = dataclasses.replace(reg, inner=inner, outer=outer)
        out.append((other, False))
    return out


def vet_drive(
    drive: Drive,
    rec: ContinuousFilter | None = None,
    rec_derate: float = 1.0,
    notch: ContinuousFilter | None = None,
) -> tuple[LoopResult, ...]:
    """Vet "none", "rec" (if given) and "notch" (if given) at every speed-loop rate."""
    plant = plant_model(drive.mechanics, loop_regulator(drive))
    jt = drive.mechanics.total_inertia
    w0 = drive.mechanics.resonance
    out: list[LoopResult] = []
    for reg, configured in regulator_rates(drive.speed_regulator):
        out.append(vet_loop(plant, reg, jt, w0, "none", configured=configured))
        if rec is not None:
            out.append(vet_loop(plant, reg, jt, w0, "rec", rec, rec_derate, configured))
        if notch is not None:
            out.append(vet_loop(plant, reg, jt, w0, "notch", notch, 1.0, configured))
    return tuple(out)


def vet_multimass(
    drive: Drive,
    rec: ContinuousFilter | None,
    rec_derate: float = 1.0,
    notch: ContinuousFilter | None = None,
    load_factors: tuple[float, ...] = (1.0 / 1.5, 1.5),
) -> tuple[LoopResult, ...]:
    """Compensations designed on the equivalent model, vetted on the fuller plants.

    The full multi-mass model (when configured: its higher modes must stay
    stable, thesis 14.2.2.2) and the two-inertia model with the load inertia
    scaled by each of ``load_factors`` at constant stiffness (thesis
    14.2.2.3), all at the configured speed-loop rates and nominal gains.
    """
    reg = drive.speed_regulator
    mech = drive.mechanics
    jt = mech.total_inertia
    w0 = mech.resonance
    plants: list[Plant] = []
    if drive.multimass is not None:
        plants.append(plant_model(drive.multimass, loop_regulator(drive)))
    for f in load_factors:
        scaled = dataclasses.replace(mech, load_inertia=mech.load_inertia * f)
        label = f"two-inertia J2 x{f:.4g} (w0 {scaled.resonance:.1f} rad/s)"
        plants.append(plant_model(scaled, loop_regulator(drive), label=label))
    out: list[LoopResult] = []
    for plant in plants:
        comps: list[tuple[str, ContinuousFilter | None, float]] = [("none", None, 1.0)]
        if rec is not None:
            comps.append(("rec", rec, rec_derate))
        if notch is not None:
            comps.append(("notch", notch, 1.0))
        for comp, filt, der in comps:
            out.append(vet_loop(plant, reg, jt, w0, comp, filt, der, configured=True))
    return tuple(out)
