"""Chapter 7 margins of the REC ("inner-inner") loop, as the thesis computes them.

* **Multiplicative stability margin, eq. 7.16/7.17.** With the perturbed
  loop ``G~ = G (1 + E)`` the REC loop stays stable while
  ``|E(jw)| < |1 + 1/G(jw)|`` at every w, ``G = -R G_tau e^{-jw Td}`` the
  nominal REC loop (exact delay). Reported: the least allowable
  ``|1 + 1/G|`` and where.
* **Unmodelled lag, eq. 7.18/7.19.** A series lag ``a/(s+a)`` is
  ``1 + E`` with ``E(s) = -s/(s+a)``; the margin of eq. 7.17 is then
  ``min_w |1 + 1/G| / |E|`` (dB, positive: stable by the small-gain test).
  The sweep runs from the open-loop resonance w0 up to 30 x w0, plus the
  300 rad/s lag of sec. 7.3 (about 3 dB for the lab drive), with the actual
  closed-loop verdict (Pade damping, exact-delay stability) beside it.
* **Output-gain sweep.** The REC's output gain scaled 0.25 .. 2 x: REC loop
  damping and exact-delay stability at each.
* **Safe ranges** of delay, torque regulator bandwidth, stiffness and lag
  over which the REC loop keeps ``rec.damping_floor`` (Pade damping, as the
  thesis' root loci) and the largest delay it survives exactly (Nyquist, as
  sec. 7.2), for *both* dynamics choices (compensator and estimator: the
  other one is designed from the same drive file). Thesis targets: at
  10 ms plant delay the estimator-dynamics REC is unstable and the
  compensator-dynamics one is not (sec. 7.2); the stiffness can vary about
  80-130 % keeping 20 % damping (sec. 7.5, compensator dynamics).

Delays here are the continuous loops' delay of :mod:`recgen.design.delay_budget`
(the plant delay plus the hold's half sample), as the thesis' "plant delay".
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, overload

import numpy as np
from numpy.typing import NDArray

from recgen.core.drive import Drive
from recgen.core.errors import DesignError
from recgen.core.filters import ContinuousFilter
from recgen.design.delay_budget import loop_regulator
from recgen.design.delay_margins import rhp_roots_exact_delay
from recgen.design.loop_plant import Plant, plant_model, stage_matrices
from recgen.design.loop_plant import stage_poles as _stage_poles
from recgen.design.rec_discrete import design_rec_as_configured
from recgen.design.robustness import bisect_edge, least_resonant_damping, with_sensor_lag
from recgen.models.speed_regulator import SpeedGains

__all__ = [
    "THESIS_LAG_RAD_S",
    "LagPoint",
    "GainPoint",
    "SafeRange",
    "Chapter7",
    "multiplicative_margin",
    "lag_margin_db",
    "rec_loop_verdict",
    "safe_ranges",
    "chapter7_margins",
]

#: The unmodelled lag of sec. 7.3 (3 dB margin at the lab, both dynamics).
THESIS_LAG_RAD_S = 300.0
_NO_SPEED = SpeedGains("conventional", 0.0, 0.0, 0.0)


def _grid(w0: float, delay: float) -> NDArray[np.float64]:
    hi = max(300.0 * w0, 50.0 / delay if delay > 0 else 0.0)
    return np.geomspace(1e-2 * w0, hi, 6000)


def _rec_loop(
    plant: Plant, rec: ContinuousFilter, w: NDArray[np.float64]
) -> NDArray[np.complex128]:
    """``G(jw) = -R(jw) G_tau(jw) e^{-jw Td}``: the REC loop opened at the torque reference."""
    g_tau, _ = plant.response(w)
    loop: NDArray[np.complex128] = (
        -rec.frequency_response(w) * g_tau * np.exp(-1j * w * plant.delay)
    )
    return loop


def multiplicative_margin(
    plant: Plant, rec: ContinuousFilter, w: NDArray[np.float64]
) -> tuple[NDArray[np.float64], float, float]:
    """``|1 + 1/G(jw)|`` on ``w`` (eq. 7.17), its least value and where."""
    g = _rec_loop(plant, rec, w)
    m = np.abs(1.0 + 1.0 / g)
    i = int(np.argmin(m))
    return m, float(m[i]), float(w[i])


def lag_margin_db(
    margin: NDArray[np.float64], w: NDArray[np.float64], lag: float
) -> tuple[float, float]:
    """``min_w 20 log10(|1 + 1/G| / |E|)`` for ``E = -s/(s+lag)``, and where (eq. 7.17-7.19)."""
    e = np.abs(1j * w / (1j * w + lag))
    r = 20.0 * np.log10(margin / e)
    i = int(np.argmin(r))
    return float(r[i]), float(w[i])


@overload
def rec_loop_verdict(
    plant: Plant, rec: ContinuousFilter, band: tuple[float, float], *, exact: Literal[True] = True
) -> tuple[float | None, bool, bool]: ...


@overload
def rec_loop_verdict(
    plant: Plant, rec: ContinuousFilter, band: tuple[float, float], *, exact: Literal[False]
) -> tuple[float | None, bool, None]: ...


def rec_loop_verdict(
    plant: Plant, rec: ContinuousFilter, band: tuple[float, float], *, exact: bool = True
) -> tuple[float | None, bool, bool | None]:
    """REC loop alone: (least resonant damping, Pade model; Pade stable; exact-delay stable).

    ``exact=False`` leaves out the (slower) exact-delay root count (None).
    """
    cut = stage_matrices(plant, rec.state_space(), None, _NO_SPEED, "rec")
    ev, free = _stage_poles(cut, plant, "rec")
    z = least_resonant_damping(ev, band)
    pade = bool(np.all(ev.real < 0.0))
    if not exact:
        return z, pade, None
    stable = rhp_roots_exact_delay(cut.a, cut.b_ud, cut.c_v, plant.delay, origin_roots=free) == 0
    return z, pade, stable


@dataclass(frozen=True)
class LagPoint:
    """One unmodelled lag: eq. 7.17 margin and what the closed REC loop does."""

    lag_rad_s: float
    ratio_to_resonance: float
    margin_db: float
    at_rad_s: float
    damping: float | None
    stable_exact_delay: bool


@dataclass(frozen=True)
class GainPoint:
    """The REC output gain scaled by ``factor``."""

    factor: float
    output_gain: float
    damping: float | None
    stable_exact_delay: bool


@dataclass(frozen=True)
class SafeRange:
    """Safe ranges of one dynamics choice (None where not even nominal keeps the floor)."""

    dynamics: str
    designed: bool  # the configured choice (else designed here for comparison)
    delay_s: tuple[float, float] | None
    max_delay_exact_s: float | None  # largest plant delay with the REC loop exactly stable
    torque_bandwidth_rad_s: tuple[float, float] | None
    stiffness_ratio: tuple[float, float] | None  # K / K_nominal
    resonance_ratio: tuple[float, float] | None  # sqrt of the stiffness ratio
    min_lag_rad_s: float | None
    error: str | None = None
    #: True when the REC loop is still exactly stable at the end of the delay search
    #: (3 x the design delay + 5 ms): max_delay_exact_s is then a lower bound
    max_delay_open_ended: bool = False

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


@dataclass(frozen=True)
class Chapter7:
    """All chapter 7 margins of one drive's REC."""

    damping_floor: float
    multiplicative_margin_min: float
    multiplicative_margin_at_rad_s: float
    lag_sweep: tuple[LagPoint, ...]
    thesis_lag: LagPoint
    gain_sweep: tuple[GainPoint, ...]
    safe_ranges: tuple[SafeRange, ...]

    def to_dict(self) -> dict[str, Any]:
        """The top-level ``chapter7`` object of design.json."""
        return {
            "damping_floor": self.damping_floor,
            "multiplicative_margin": {
                "min": self.multiplicative_margin_min,
                "min_db": 20.0 * math.log10(self.multiplicative_margin_min),
                "at_rad_s": self.multiplicative_margin_at_rad_s,
            },
            "lag_sweep": [dataclasses.asdict(p) for p in self.lag_sweep],
            "thesis_lag": dataclasses.asdict(self.thesis_lag),
            "output_gain_sweep": [dataclasses.asdict(p) for p in self.gain_sweep],
            "safe_ranges": [s.to_dict() for s in self.safe_ranges],
        }


def _range(
    ok: Callable[[float], bool], nominal: float, lo: float, hi: float, log: bool = True
) -> tuple[float, float] | None:
    """Contiguous range around ``nominal`` inside [lo, hi] where ``ok`` holds, or None."""
    if not ok(nominal):
        return None
    low = lo if ok(lo) else bisect_edge(ok, nominal, lo, log)
    high = hi if ok(hi) else bisect_edge(ok, nominal, hi, log)
    return (float(low), float(high))


def safe_ranges(drive: Drive, rec: ContinuousFilter, dynamics: str, designed: bool) -> SafeRange:
    """Safe ranges of the REC loop of ``rec`` (see the module docstring)."""
    floor = drive.rec.damping_floor
    mech, tr = drive.mechanics, loop_regulator(drive)
    w0 = mech.resonance
    band = (2.0 * drive.speed_regulator.outer, 3.0 * w0)

    def ok_plant(plant: Plant) -> bool:
        z, pade, _ = rec_loop_verdict(plant, rec, band, exact=False)
        return pade and (z is None or z >= floor)

    def with_delay(d: float) -> Plant:
        return plant_model(mech, dataclasses.replace(tr, delay=d))

    delay = _range(
        lambda d: ok_plant(with_delay(d)),
        tr.delay,
        max(tr.delay - 4e-3, 0.0),
        tr.delay + 4e-3,
        log=False,
    )

    def exact_ok(d: float) -> bool:
        return rec_loop_verdict(with_delay(d), rec, band)[2]

    max_delay: float | None = None
    open_ended = False
    if exact_ok(tr.delay):
        hi = 3.0 * tr.delay + 5e-3
        open_ended = exact_ok(hi)
        max_delay = hi if open_ended else bisect_edge(exact_ok, tr.delay, hi, log=False, steps=10)
    bw = _range(
        lambda b: ok_plant(plant_model(mech, dataclasses.replace(tr, bandwidth=b))),
        tr.bandwidth,
        0.25 * tr.bandwidth,
        4.0 * tr.bandwidth,
    )
    stiff = _range(
        lambda f: ok_plant(
            plant_model(dataclasses.replace(mech, stiffness=mech.stiffness * f), tr)
        ),
        1.0,
        0.25,
        4.0,
    )
    nominal = plant_model(mech, tr)
    lag: float | None = None
    if ok_plant(nominal):
        top = 30.0 * w0

        def lag_ok(a: float) -> bool:
            return ok_plant(with_sensor_lag(nominal, a))

        lag = None if not lag_ok(top) else (w0 if lag_ok(w0) else bisect_edge(lag_ok, top, w0))
    return SafeRange(
        dynamics=dynamics,
        designed=designed,
        delay_s=delay,
        max_delay_exact_s=None if max_delay is None else float(max_delay),
        torque_bandwidth_rad_s=bw,
        stiffness_ratio=stiff,
        resonance_ratio=None if stiff is None else (math.sqrt(stiff[0]), math.sqrt(stiff[1])),
        min_lag_rad_s=None if lag is None else float(lag),
        max_delay_open_ended=open_ended,
    )


def chapter7_margins(drive: Drive, rec: ContinuousFilter, points: int = 7) -> Chapter7:
    """Every chapter 7 margin of ``rec`` on ``drive``'s design plant, both dynamics' ranges."""
    plant = plant_model(drive.mechanics, loop_regulator(drive))
    w0 = drive.mechanics.resonance
    band = (2.0 * drive.speed_regulator.outer, 3.0 * w0)
    w = _grid(w0, plant.delay)
    m, m_min, m_at = multiplicative_margin(plant, rec, w)

    def lag_point(a: float) -> LagPoint:
        db, at = lag_margin_db(m, w, a)
        z, _, exact = rec_loop_verdict(with_sensor_lag(plant, a), rec, band)
        return LagPoint(float(a), float(a / w0), db, at, z, exact)

    lags = tuple(lag_point(float(a)) for a in w0 * np.geomspace(1.0, 30.0, points))
    gains: list[GainPoint] = []
    for f in np.geomspace(0.25, 2.0, points):
        scaled = dataclasses.replace(rec, gain=rec.gain * float(f))
        z, _, exact = rec_loop_verdict(plant, scaled, band)
        gains.append(GainPoint(float(f), float(f) * drive.rec.output_gain, z, exact))
    ranges = [safe_ranges(drive, rec, drive.rec.dynamics, True)]
    other = "compensator" if drive.rec.dynamics == "estimator" else "estimator"
    try:
        alt = dataclasses.replace(drive, rec=dataclasses.replace(drive.rec, dynamics=other))
        ranges.append(safe_ranges(alt, design_rec_as_configured(alt).filter, other, False))
    except DesignError as exc:
        ranges.append(SafeRange(other, False, None, None, None, None, None, None, str(exc)))
    ranges.sort(key=lambda r: r.dynamics)
    return Chapter7(
        damping_floor=drive.rec.damping_floor,
        multiplicative_margin_min=m_min,
        multiplicative_margin_at_rad_s=m_at,
        lag_sweep=lags,
        thesis_lag=lag_point(THESIS_LAG_RAD_S),
        gain_sweep=tuple(gains),
        safe_ranges=tuple(ranges),
    )
