"""The two-dimensional control chart (thesis ch. 17): Monte Carlo over the uncertain plant.

The thesis' answer to "will it hold on the mill" is statistical: perturb the
plant parameters the design is least sure of, close the loops with the
compensation designed on the nominal plant, and mark each draw's resonant
peak; a 95 % ellipse around the marks is the control region against which
measured data are judged. Here, per draw:

* the torque regulator bandwidth ``Tr``, the delay ``Td``, the stiffness
  ``K``, the motor and load inertias ``J1``, ``J2`` are each multiplied by
  ``1 + e``, ``e`` normal with zero mean and variance ``variance`` (0.01 in
  the thesis, sec. 17.6; "relative" is our reading of it), from one seeded
  generator (:func:`numpy.random.default_rng`), so one seed gives
  byte-identical results;
* the plant damping ``L`` stays as designed (the thesis does not vary it);
* the filters (continuous REC and notch) and the speed gains (tuned on the
  nominal inertia) stay as designed;
* the peak gains (dB) of speed reference -> motor speed and torque
  reference -> shaft torque over the resonant band, for compensation off,
  notch and REC (the closed-loop formulas of :func:`recgen.design.loop_vetting.vet_loop`,
  exact delay), evaluated for all draws at once on one frequency grid (in
  blocks, to bound memory) with a parabolic refinement of each peak.

Each draw's closed loop (all loops closed) is also checked for stability, by
the same criterion for the draws and the nominal plant: sampled
(:func:`recgen.design.sampled.loop_matrices`, the frame's monodromy matrix
with spectral radius under 1; the REC and the notch as their stored
sections, at their periods) when :mod:`recgen.vetting` hands the sections
in (:func:`check_stability`), else the continuous loop with the exact delay
(the root count of :func:`recgen.design.delay_margins.rhp_roots_exact_delay`,
for all draws at once). An unstable
loop has no gain: its "peak" is left out of every statistic, the nominal
of an unstable nominal plant is None (JSON null), and the stable share of
the draws comes with its 95 % Wilson score interval.

The ellipse in the plane (speed peak, torque peak) comes from the sample
covariance of the stable draws: semi-axes ``sqrt(c2 lambda_i)`` with ``c2 = chi2_2(0.95) =
-2 ln 0.05 = 5.991``, angle of the major axis. The Low/Nominal/High table
(thesis tables 17-1, 17-2) gives, per peak, the nominal plant's value and
the ellipse's extent along that axis (mean +- sqrt(c2 var)); the differences
(table 17-3) are the nominal peaks minus the uncompensated one.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy.stats
from numpy.typing import NDArray

from recgen.core.advice import Failure, Figure
from recgen.core.chart_defaults import (
    DEFAULT_DRAWS,
    DEFAULT_MAX_UNSTABLE,
    DEFAULT_SEED,
    DEFAULT_VARIANCE,
    MIN_DRAWS,
)
from recgen.core.drive import Drive, SpeedRegulator
from recgen.core.errors import DesignError, InputError
from recgen.core.filters import ContinuousFilter
from recgen.design.delay_budget import loop_regulator
from recgen.design.delay_margins import MAX_PHASE_POINTS, rhp_roots_exact_delay
from recgen.design.loop_plant import Plant, stage_matrices
from recgen.design.ltr import jw
from recgen.design.sampled import loop_matrices, monodromy
from recgen.models.speed_regulator import SpeedGains, speed_gains

__all__ = [
    "CHI2_95_2DOF",
    "COMPENSATIONS",
    "CONFIDENCE",
    "STABILITY_CONTINUOUS",
    "ChartSettings",
    "ChartSampling",
    "Ellipse",
    "Triple",
    "CompensationChart",
    "ControlChart",
    "chart_settings",
    "speed_loop_period",
    "control_chart",
    "check_stability",
    "chart_problems",
    "loops_stable",
    "wilson_interval",
    "ellipse_of",
    "peak_gains",
    "read_measured",
]

#: 95 % quantile of chi-square with 2 degrees of freedom, -2 ln(0.05).
CHI2_95_2DOF = -2.0 * math.log(0.05)
COMPENSATIONS = ("none", "notch", "rec")
#: Perturbed parameters, in the order of the random columns.
PARAMETERS = ("torque_bandwidth", "delay", "stiffness", "motor_inertia", "load_inertia")
GRID_POINTS = 400
BLOCK = 1000
#: Confidence level of the stable fraction's interval.
CONFIDENCE = 0.95
#: How the continuous check is named in design.json and on the sheet.
STABILITY_CONTINUOUS = "continuous loop, exact delay (argument principle)"
_LABEL = {"none": "uncompensated", "notch": "notch", "rec": "REC"}


@dataclass(frozen=True)
class ChartSettings:
    """The chart's settings as used: an option, else the drive's ``[chart]``, else the default."""

    draws: int
    seed: int
    variance: float
    max_unstable: float


def chart_settings(
    drive: Drive,
    draws: int | None = None,
    seed: int | None = None,
    variance: float | None = None,
    max_unstable: float | None = None,
) -> ChartSettings:
    """Resolve each setting: the argument (a command-line option) over ``[chart]`` over default."""
    spec = drive.chart

    def pick(given: float | None, written: float | None, default: float) -> float:
        return given if given is not None else written if written is not None else default

    return ChartSettings(
        draws=int(pick(draws, spec.draws, DEFAULT_DRAWS)),
        seed=int(pick(seed, spec.seed, DEFAULT_SEED)),
        variance=float(pick(variance, spec.variance, DEFAULT_VARIANCE)),
        max_unstable=float(pick(max_unstable, spec.max_unstable, DEFAULT_MAX_UNSTABLE)),
    )


def speed_loop_period(drive: Drive) -> float:
    """The speed regulator's period, at which the sampled check runs the speed loops:
    the drive's one speed-loop rate (``[speed_regulator] sample_time``), as
    :func:`recgen.vetting.vet_sampled` samples the design's loops."""
    return drive.speed_sample_time


@dataclass(frozen=True, eq=False)
class ChartSampling:
    """What the sampled stability check runs: each filter's sections as stored, at its period."""

    rec_sos: NDArray[np.float64]
    notch_sos: NDArray[np.float64]
    rec_period: float
    speed_period: float
    source: str = "f64 sections as stored"
    #: the notch's own period (None: with the speed regulator)
    notch_period: float | None = None
    #: subtracted from each draw's delay: the draws carry the continuous loops' delay
    #: (plant delay + the hold's half sample); the sampled loop models the hold exactly
    hold_s: float = 0.0

    def describe(self) -> str:
        """How design.json and the sheet name the check."""
        return (
            f"sampled loop ({self.source}; REC every {self.rec_period * 1e3:g} ms, speed "
            f"regulator and notch every {self.speed_period * 1e3:g} ms), spectral radius < 1"
        )


def wilson_interval(
    successes: int, trials: int, confidence: float = CONFIDENCE
) -> tuple[float, float]:
    """Wilson score interval ``(low, high)`` of a binomial proportion.

    ``(p + z^2/2n -+ z sqrt(p (1 - p)/n + z^2/4n^2)) / (1 + z^2/n)`` with
    ``z`` the two-sided normal quantile: it stays inside [0, 1] and keeps its
    coverage near 0 and 1, where a chart's stable share usually sits.
    """
    if trials <= 0:
        raise ValueError("trials must be positive")
    z = float(scipy.stats.norm.ppf(0.5 + 0.5 * confidence))
    p = successes / trials
    z2n = z * z / trials
    centre = (p + 0.5 * z2n) / (1.0 + z2n)
    half = z / (1.0 + z2n) * math.sqrt(p * (1.0 - p) / trials + 0.25 * z2n / trials)
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclass(frozen=True)
class Ellipse:
    """The 95 % control ellipse: centre, semi-axes (major first) and major-axis angle."""

    center: tuple[float, float]
    axes: tuple[float, float]
    angle_deg: float

    def contains(self, x: float, y: float, cov: NDArray[np.float64]) -> bool:
        """Whether ``(x, y)`` is inside (Mahalanobis distance squared <= c2)."""
        d = np.array([x - self.center[0], y - self.center[1]])
        return bool(d @ np.linalg.solve(cov, d) <= CHI2_95_2DOF)

    def to_dict(self) -> dict[str, Any]:
        return {"center": list(self.center), "axes": list(self.axes), "angle_deg": self.angle_deg}


@dataclass(frozen=True)
class Triple:
    """Low / nominal / high of one peak (dB); None where there is no gain to give.

    ``nominal`` is None when the nominal loop is unstable; ``low`` and
    ``high`` when fewer than three draws are stable (no ellipse).
    """

    low: float | None
    nominal: float | None
    high: float | None

    def to_dict(self) -> dict[str, Any]:
        return {"low": self.low, "nominal": self.nominal, "high": self.high}


@dataclass(frozen=True, eq=False)
class CompensationChart:
    """One compensation's scatter, table row, ellipse and stability.

    ``speed_db``/``torque_db`` hold every draw's peak (an unstable draw's is
    no gain); ``stable`` says which draws count (None: not checked, all do).
    """

    compensation: str
    speed_peak_db: Triple
    torque_peak_db: Triple
    ellipse: Ellipse | None
    covariance: NDArray[np.float64] | None
    speed_db: NDArray[np.float64]  # per draw
    torque_db: NDArray[np.float64]
    speed_peak_rad_s: float | None  # nominal plant's peak frequencies (None: unstable)
    torque_peak_rad_s: float | None
    measured_inside: tuple[bool | None, ...] = ()
    stable: NDArray[np.bool_] | None = None  # per draw
    nominal_stable: bool | None = None
    stable_fraction: float | None = None
    stable_fraction_ci: tuple[float, float] | None = None

    @property
    def stable_draws(self) -> int | None:
        return None if self.stable is None else int(np.count_nonzero(self.stable))

    @property
    def unstable_draws(self) -> int | None:
        stable = self.stable_draws
        return None if self.stable is None or stable is None else self.stable.size - stable

    def to_dict(self) -> dict[str, Any]:
        return {
            "speed_peak_db": self.speed_peak_db.to_dict(),
            "torque_peak_db": self.torque_peak_db.to_dict(),
            "ellipse": None if self.ellipse is None else self.ellipse.to_dict(),
            "nominal_speed_peak_rad_s": self.speed_peak_rad_s,
            "nominal_torque_peak_rad_s": self.torque_peak_rad_s,
            "measured_inside": list(self.measured_inside),
            "nominal_stable": self.nominal_stable,
            "stable_fraction": self.stable_fraction,
            "stable_fraction_ci": (
                None if self.stable_fraction_ci is None else list(self.stable_fraction_ci)
            ),
            "stable_draws": self.stable_draws,
            "unstable_draws": self.unstable_draws,
        }


@dataclass(frozen=True, eq=False)
class _Inputs:
    """What the chart was drawn from, kept so that its stability can be checked later."""

    drive: Drive
    rec: ContinuousFilter
    notch: ContinuousFilter
    gains: dict[str, SpeedGains]
    params: NDArray[np.float64]  # row 0 the nominal plant, then one row per draw
    peaks: dict[
        str, tuple[NDArray[np.float64], ...]
    ]  # speed dB, torque dB, speed w, torque w per row


@dataclass(frozen=True, eq=False)
class ControlChart:
    """The Monte Carlo control chart of one drive.

    ``stability`` names how the draws were checked (None: not yet, see
    :func:`check_stability`).
    """

    draws: int
    seed: int
    variance: float
    band_rad_s: tuple[float, float]
    charts: dict[str, CompensationChart]
    measured: tuple[tuple[str, float, float], ...] = ()
    max_unstable: float = DEFAULT_MAX_UNSTABLE
    stability: str | None = None
    inputs: _Inputs | None = field(default=None, repr=False)

    def differences_db(self) -> dict[str, dict[str, float | None]]:
        """Nominal peaks minus the uncompensated ones (thesis table 17-3); None if unstable."""
        base = self.charts["none"]

        def diff(a: float | None, b: float | None) -> float | None:
            return None if a is None or b is None else a - b

        return {
            c: {
                "speed_peak_db": diff(ch.speed_peak_db.nominal, base.speed_peak_db.nominal),
                "torque_peak_db": diff(ch.torque_peak_db.nominal, base.torque_peak_db.nominal),
            }
            for c, ch in self.charts.items()
            if c != "none"
        }

    def to_dict(self) -> dict[str, Any]:
        """The top-level ``control_chart`` object of design.json."""
        out: dict[str, Any] = {
            "draws": self.draws,
            "seed": self.seed,
            "variance": self.variance,
            "max_unstable": self.max_unstable,
            "stability": self.stability,
            "confidence": CONFIDENCE,
            "parameters": list(PARAMETERS),
            "band_rad_s": list(self.band_rad_s),
            "chi2_95": CHI2_95_2DOF,
            "differences_db": self.differences_db(),
            "measured": [
                {"compensation": c, "speed_peak_db": x, "torque_peak_db": y}
                for c, x, y in self.measured
            ],
        }
        out.update({c: ch.to_dict() for c, ch in self.charts.items()})
        return out


def _refined_peak(
    w: NDArray[np.float64], db: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per row: the largest interior local maximum (else the maximum), parabola-refined in log w."""
    interior = (db[:, 1:-1] > db[:, :-2]) & (db[:, 1:-1] >= db[:, 2:])
    masked = np.where(interior, db[:, 1:-1], -np.inf)
    has = np.any(interior, axis=1)
    i = np.where(has, np.argmax(masked, axis=1) + 1, np.argmax(db, axis=1))
    i = np.clip(i, 1, w.size - 2)
    rows = np.arange(db.shape[0])
    y0, y1, y2 = db[rows, i - 1], db[rows, i], db[rows, i + 1]
    den = y0 - 2.0 * y1 + y2
    off = np.where(den < 0.0, 0.5 * (y0 - y2) / np.where(den < 0.0, den, 1.0), 0.0)
    off = np.clip(off, -1.0, 1.0)
    peak = y1 - 0.25 * (y0 - y2) * off
    lw = np.log(w)
    step = lw[i + 1] - lw[i]
    return np.exp(lw[i] + off * step), np.maximum(peak, y1)


def plant_responses(
    params: NDArray[np.float64],
    damping: float,
    w: NDArray[np.float64],
    order: int = 1,
    regulator_damping: float = 0.7,
) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """Delayed torque reference -> (shaft torque, motor speed) of plants ``params`` (rows).

    Two-inertia mechanics behind the lag ``Tr/(s+Tr)`` (``order=2``: the
    second-order ``Tr^2/(s^2 + 2 zr Tr s + Tr^2)``, ``zr = regulator_damping``) and ``exp(-s Td)``:
    ``tau_s/T = (K + L s) / J1 / (s^2 + (L/Je) s + K/Je)``,
    ``w_m/T = (1 - tau_s/T) / (J1 s)``. ``params`` columns follow
    :data:`PARAMETERS`; ``damping`` is the plant's L (pu).
    """
    s = 1j * w[None, :]
    tr, td, k, j1, j2 = (params[:, i : i + 1] for i in range(5))
    je = j1 * j2 / (j1 + j2)
    if order == 2:
        lag = tr * tr / (s * s + 2.0 * regulator_damping * tr * s + tr * tr)
    else:
        lag = tr / (s + tr)
    drive_in = lag * np.exp(-s * td)
    h_tau = (k + damping * s) / j1 / (s * s + damping / je * s + k / je)
    return drive_in * h_tau, drive_in * (1.0 - h_tau) / (j1 * s)


def peak_gains(
    gt: NDArray[np.complex128],
    gw: NDArray[np.complex128],
    reg: SpeedRegulator,
    total_inertia: float,
    compensation: str,
    filt: ContinuousFilter | None,
    derate: float,
    w: NDArray[np.float64],
    db_plant: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Speed and torque peaks (dB) and their frequencies, one per row of ``gt``/``gw``.

    The closed loops of :func:`recgen.design.loop_vetting.vet_loop`: with
    ``D = 1 - R gt + K3 N (1 + C_o) gw``, torque reference -> shaft torque
    ``gt / D`` and speed reference -> speed ``gw (K3 N C_ref + FF) / D``.
    ``db_plant`` is ``(|gt|, |gw|)`` in dB when already known (shared by the
    compensations). Returns ``(speed_db, torque_db, speed_w, torque_w)``.
    """
    gains = speed_gains(reg, total_inertia, derate)
    s = jw(w)[None, :]
    r = np.zeros_like(w, dtype=complex)
    nn = np.ones_like(w, dtype=complex)
    if compensation in ("rec", "notch"):
        if filt is None:
            raise ValueError(f"the {compensation} peaks need its filter")
        if compensation == "rec":
            r = filt.frequency_response(w)
        else:
            nn = filt.frequency_response(w)
    if gains.kind == "conventional":
        c_o = gains.k1 * (1.0 / s + gains.k2)
        c_ref = c_o
    else:
        c_o = gains.k1 / s
        c_ref = c_o + gains.k2
    ff: NDArray[np.complex128] | float = 0.0
    if gains.feedforward is not None:
        ff = total_inertia * gains.feedforward * s / (s + gains.feedforward)
    a_r = r[None, :] if np.ndim(r) else r
    b_w = (gains.k3 * nn * (1.0 + c_o)).reshape(1, -1)
    delta = 1.0 - a_r * gt + b_w * gw
    ld = 10.0 * np.log10(delta.real**2 + delta.imag**2)
    if db_plant is None:
        db_plant = _db(gt), _db(gw)
    ref = np.broadcast_to(gains.k3 * nn * c_ref + ff, (1, w.size))
    sw, sdb = _refined_peak(w, db_plant[1] + _db(ref) - ld)
    tw, tdb = _refined_peak(w, db_plant[0] - ld)
    return sdb, tdb, sw, tw


def _db(h: NDArray[np.complex128]) -> NDArray[np.float64]:
    """20 log10 |h| without the square root."""
    db: NDArray[np.float64] = 10.0 * np.log10(h.real**2 + h.imag**2)
    return db


def ellipse_of(
    x: NDArray[np.float64], y: NDArray[np.float64]
) -> tuple[Ellipse, NDArray[np.float64]]:
    """95 % ellipse of the points (sample covariance, chi-square 2 dof) and the covariance."""
    cov = np.cov(np.vstack([x, y]), ddof=1)
    lam, vec = np.linalg.eigh(cov)
    major = vec[:, 1]
    angle = math.degrees(math.atan2(major[1], major[0]))
    if angle > 90.0:
        angle -= 180.0
    elif angle <= -90.0:
        angle += 180.0
    major_axis, minor_axis = (float(math.sqrt(CHI2_95_2DOF * max(v, 0.0))) for v in lam[::-1])
    axes = (major_axis, minor_axis)
    return Ellipse((float(np.mean(x)), float(np.mean(y))), axes, angle), cov


def read_measured(path: str | Path) -> tuple[tuple[str, float, float], ...]:
    """Measured points: a CSV with columns ``compensation,speed_peak_db,torque_peak_db``."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"--measured {path}: cannot read it ({exc}): give a UTF-8 CSV") from None
    rows = list(csv.DictReader(text.splitlines()))
    need = {"compensation", "speed_peak_db", "torque_peak_db"}
    if not rows or not need <= set(rows[0]):
        raise InputError(
            f"--measured {path}: needs a header line with columns "
            "compensation,speed_peak_db,torque_peak_db and at least one row"
        )
    out: list[tuple[str, float, float]] = []
    for n, row in enumerate(rows, start=2):
        comp = (row["compensation"] or "").strip()
        if comp not in COMPENSATIONS:
            raise InputError(
                f"--measured {path} line {n}: compensation {comp!r} is not one of "
                f"{', '.join(COMPENSATIONS)}"
            )
        try:
            x, y = float(row["speed_peak_db"]), float(row["torque_peak_db"])
        except (TypeError, ValueError):
            raise InputError(
                f"--measured {path} line {n}: speed_peak_db and torque_peak_db must be numbers (dB)"
            ) from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise InputError(f"--measured {path} line {n}: the peaks must be finite numbers (dB)")
        out.append((comp, x, y))
    return tuple(out)


def _draw_plant(
    row: NDArray[np.float64],
    damping: float,
    pade_order: int,
    order: int = 1,
    regulator_damping: float | None = None,
) -> Plant:
    """The delay-free plant of one row of parameters (:data:`PARAMETERS`).

    :func:`recgen.design.loop_plant.plant_model`'s two-inertia plant written out
    (states: regulator torque (and its rate for a second-order regulator
    ``wr^2 / (s^2 + 2 zr wr s + wr^2)``), twist, motor and load speed), without
    python-control's system objects, which would cost a third of the check.
    """
    tr, td, k, j1, j2 = (float(x) for x in row)
    mech = np.array(
        [
            [0.0, 1.0, -1.0],
            [-k / j1, -damping / j1, damping / j1],
            [k / j2, damping / j2, -damping / j2],
        ]
    )
    if order == 2:
        zr = 0.7 if regulator_damping is None else regulator_damping
        reg_a = np.array([[0.0, 1.0], [-tr * tr, -2.0 * zr * tr]])
        reg_b = np.array([0.0, tr * tr])
    else:
        reg_a, reg_b = np.array([[-tr]]), np.array([tr])
    nr = reg_a.shape[0]
    a = np.zeros((nr + 3, nr + 3))
    a[:nr, :nr] = reg_a
    a[nr:, nr:] = mech
    a[nr + 1, 0] = 1.0 / j1  # the regulator's torque drives the motor
    b = np.zeros(nr + 3)
    b[:nr] = reg_b
    c_tau = np.zeros(nr + 3)
    c_tau[nr:] = [k, damping, -damping]
    c_w = np.zeros(nr + 3)
    c_w[nr + 1] = 1.0
    return Plant(a=a, b=b, c_tau=c_tau, c_w=c_w, delay=td, pade_order=pade_order)


#: Frequencies of the base grid of the exact-delay count (as rhp_roots_exact_delay's).
_PHASE_GRID = 1500
#: Largest phase step left unrefined between two frequencies (rad).
_PHASE_JUMP = 0.3
#: Draws evaluated at once (bounds the memory: draws x frequencies x order).
_PHASE_BLOCK = 64


#: a delay cut ``(a, b, c, delay)`` as the batched exact-delay count takes it
_Cut = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float]


def _exact_delay_stable_many(cuts: list[_Cut]) -> NDArray[np.bool_]:
    """Whether each delay cut ``(a, b, c, delay)`` (one size) has no root with Re s >= 0.

    The count of :func:`recgen.design.delay_margins.rhp_roots_exact_delay`
    (argument principle on the same grid, refined where the phase jumps by
    more than 0.3 rad), for many loops at once: the characteristic function
    ``det(sI - a - e^{-s Td} b c) = P(s) - e^{-s Td} N(s)`` (matrix
    determinant lemma; ``P`` from the eigenvalues of ``a``, ``N`` from the
    transmission zeros of ``(a, b, c)`` and its gain) is evaluated for all
    draws on one grid scaled per draw (no division: a mode at s = 0 is no
    trouble). A loop this cannot count (no delay, a winding the grid cannot
    follow) is left to the one-loop function.
    """
    count = len(cuts)
    out = np.zeros(count, dtype=bool)
    if count == 0:
        return out
    a = np.stack([c[0] for c in cuts])
    b = np.stack([c[1] for c in cuts])
    cc = np.stack([c[2] for c in cuts])
    td = np.array([c[3] for c in cuts], dtype=float)
    n = a.shape[1]
    bc = b[:, :, None] * cc[:, None, :]
    turns = np.exp(1j * np.arange(8))[None, :, None, None]
    ring = np.linalg.eigvals(a[:, None] + turns * bc[:, None])
    with np.errstate(divide="ignore"):
        rho = np.maximum(np.max(np.abs(ring), axis=(1, 2)), 1.0 / td)
    poles = np.linalg.eigvals(a)
    zeros = np.full((count, n), np.nan + 0j)
    gain = np.zeros(count, dtype=complex)
    single = np.zeros(count, dtype=bool)  # left to rhp_roots_exact_delay
    pencil_b = np.zeros((n + 1, n + 1))
    pencil_b[:n, :n] = np.eye(n)
    for i in range(count):
        if td[i] <= 0.0:
            single[i] = True
            continue
        m = np.zeros((n + 1, n + 1))
        m[:n, :n], m[:n, n], m[n, :n] = a[i], b[i], cc[i]
        with np.errstate(divide="ignore", invalid="ignore"):
            z = scipy.linalg.eigvals(m, pencil_b)
        z = z[np.isfinite(z) & (np.abs(z) < 1e8 * rho[i])]
        zeros[i, : z.size] = z
        s0 = 1j * rho[i]
        g0 = cc[i] @ np.linalg.solve(s0 * np.eye(n) - a[i], b[i].astype(complex))
        gain[i] = g0 * np.prod(s0 - poles[i]) / np.prod(s0 - z)
    base = np.concatenate([[0.0], np.geomspace(1e-6, 2e3 * max(n, 1), _PHASE_GRID)])

    def phase(rows: NDArray[np.intp], w: NDArray[np.float64]) -> NDArray[np.float64]:
        """arg f(jw) for pairs (row, w)."""
        s = 1j * w
        p = np.prod(s[:, None] - poles[rows], axis=1)
        zr = zeros[rows]
        num = np.prod(np.where(np.isnan(zr), 1.0, s[:, None] - zr), axis=1)
        angle: NDArray[np.float64] = np.angle(p - np.exp(-s * td[rows]) * gain[rows] * num)
        return angle

    todo = np.nonzero(~single)[0]
    for lo in range(0, todo.size, _PHASE_BLOCK):
        rows = todo[lo : lo + _PHASE_BLOCK]
        grids = [rho[i] * base for i in rows]
        flat = phase(np.repeat(rows, base.size), np.concatenate(grids))
        phases = list(flat.reshape(rows.size, base.size))
        for k, row in enumerate(rows):

            def one_row(w: NDArray[np.float64], row: np.intp = row) -> NDArray[np.float64]:
                return phase(np.full(w.size, row), w)

            roots = _refined_count(grids[k], phases[k], one_row, n)
            if roots is None:
                single[row] = True
            else:
                out[row] = roots == 0
    for left in np.nonzero(single)[0]:
        try:
            out[left] = rhp_roots_exact_delay(a[left], b[left], cc[left], td[left]) == 0
        except DesignError:
            out[left] = False  # cannot be shown stable
    return out


def _refined_count(
    w: NDArray[np.float64],
    ph: NDArray[np.float64],
    phase: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    order: int,
) -> int | None:
    """Right-half-plane roots from the phase along the axis (None: the grid cannot follow it).

    As :func:`recgen.design.delay_margins.rhp_roots_exact_delay`: midpoints
    where the phase steps by more than 0.3 rad, then ``Z = n/2 - arg f|_0^inf / pi``.
    """
    for _ in range(25):
        jump = np.abs(np.angle(np.exp(1j * (ph[1:] - ph[:-1]))))
        bad = np.nonzero(jump > _PHASE_JUMP)[0]
        bad = bad[(w[bad + 1] - w[bad]) > 1e-9 * w[bad + 1]]
        if bad.size == 0:
            break
        if w.size + bad.size > MAX_PHASE_POINTS:
            return None
        mid = 0.5 * (w[bad] + w[bad + 1])
        w = np.insert(w, bad + 1, mid)
        ph = np.insert(ph, bad + 1, phase(mid))
    total = float(np.sum(np.angle(np.exp(1j * np.diff(ph)))))
    z = order / 2.0 - total / math.pi
    zi = round(z)
    if abs(z - zi) > 0.25:  # a root on (or extremely near) the axis
        return max(int(math.ceil(z)), 0)
    return int(zi)


def loops_stable(
    params: NDArray[np.float64],
    damping: float,
    pade_order: int,
    gains: dict[str, SpeedGains],
    rec: ContinuousFilter,
    notch: ContinuousFilter,
    sampling: ChartSampling | None = None,
    regulator: tuple[int, float | None] = (1, None),
) -> dict[str, NDArray[np.bool_]]:
    """Per compensation of ``gains``: whether each row's closed loop (all loops closed) is stable.

    ``regulator``: the torque regulator's ``(order, damping)`` (second order:
    ``wr^2 / (s^2 + 2 zr wr s + wr^2)``, the row's bandwidth its wr).

    ``sampling`` given: the sampled loop of :func:`recgen.design.sampled.loop_matrices`
    with the stored sections, stable when the frame's monodromy matrix has a
    spectral radius under 1 (one batched eigenvalue call per matrix size).
    Else the continuous loop with the exact delay has no right-half-plane
    root; a loop whose roots cannot be counted counts as unstable.
    """
    rows = np.atleast_2d(params)
    out = {c: np.zeros(rows.shape[0], dtype=bool) for c in gains}
    if sampling is None:
        realised = {"rec": rec.state_space(), "notch": notch.state_space()}
        cuts: dict[str, list[_Cut]] = {c: [] for c in gains}
    groups: dict[tuple[int, ...], list[tuple[str, int, NDArray[np.float64]]]] = {}
    for i, row in enumerate(rows):
        plant = _draw_plant(row, damping, pade_order, *regulator)
        if sampling is not None and sampling.hold_s:
            plant = dataclasses.replace(plant, delay=max(plant.delay - sampling.hold_s, 0.0))
        for comp, g in gains.items():
            if sampling is None:
                cut = stage_matrices(
                    plant,
                    realised["rec"] if comp == "rec" else None,
                    realised["notch"] if comp == "notch" else None,
                    g,
                    "outer",
                )
                cuts[comp].append((cut.a, cut.b_ud, cut.c_v, plant.delay))
                continue
            m = loop_matrices(
                plant,
                g,
                sampling.speed_period,
                rec_sos=sampling.rec_sos if comp == "rec" else None,
                rec_period=sampling.rec_period,
                notch_sos=sampling.notch_sos if comp == "notch" else None,
                notch_period=sampling.notch_period,
            )
            frame = monodromy(m)
            groups.setdefault(frame.shape, []).append((comp, i, frame))
    if sampling is None:
        return {comp: _exact_delay_stable_many(cuts[comp]) for comp in gains}
    for members in groups.values():
        radius = np.max(np.abs(np.linalg.eigvals(np.stack([f for _, _, f in members]))), axis=1)
        for (comp, i, _), r in zip(members, radius, strict=True):
            out[comp][i] = bool(r < 1.0)
    return out


def control_chart(
    drive: Drive,
    rec: ContinuousFilter,
    notch: ContinuousFilter,
    rec_derate: float = 1.0,
    draws: int | None = None,
    seed: int | None = None,
    variance: float | None = None,
    regulators: dict[str, SpeedRegulator] | None = None,
    measured: tuple[tuple[str, float, float], ...] = (),
    *,
    max_unstable: float | None = None,
    sampling: ChartSampling | None = None,
    check: bool = True,
) -> ControlChart:
    """Monte Carlo control chart of ``drive`` (see the module docstring).

    ``draws``, ``seed``, ``variance``, ``max_unstable``: None takes the
    drive's ``[chart]`` (else the default). ``regulators`` overrides the
    speed regulator per compensation (the thesis runs the biquad at 10/20
    and the REC at 5/10, sec. 17.5). ``check`` False leaves the stability
    to a later :func:`check_stability` (the pipeline's vetting of what runs,
    which has the stored sections); until then every draw counts.
    """
    settings = chart_settings(drive, draws, seed, variance, max_unstable)
    if settings.draws < MIN_DRAWS:
        raise InputError(
            f"--draws {settings.draws}: needs at least {MIN_DRAWS} draws for a covariance"
        )
    mech = drive.mechanics
    tr = loop_regulator(drive)  # the continuous loops' delay (recgen.design.delay_budget)
    nominal = np.array(
        [tr.bandwidth, tr.delay, mech.stiffness, mech.motor_inertia, mech.load_inertia]
    )
    rng = np.random.default_rng(settings.seed)
    e = rng.standard_normal((settings.draws, len(PARAMETERS))) * math.sqrt(settings.variance)
    params = nominal[None, :] * np.maximum(1.0 + e, 1e-3)
    regs = {c: drive.speed_regulator for c in COMPENSATIONS}
    regs.update(regulators or {})
    lo_band = 2.0 * min(r.outer for r in regs.values())
    band = (lo_band, 3.0 * mech.resonance)
    w = np.geomspace(band[0], band[1], GRID_POINTS)
    jt = mech.total_inertia
    derates = {c: rec_derate if c == "rec" else 1.0 for c in COMPENSATIONS}
    setup = {
        c: (regs[c], jt, c, {"rec": rec, "notch": notch}.get(c), derates[c]) for c in COMPENSATIONS
    }
    rows = np.vstack([nominal[None, :], params])
    parts: dict[
        str,
        list[
            tuple[
                NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]
            ]
        ],
    ] = {c: [] for c in COMPENSATIONS}
    for lo in range(0, rows.shape[0], BLOCK):
        gt, gw = plant_responses(
            rows[lo : lo + BLOCK], mech.damping, w, order=tr.order, regulator_damping=tr.damping
        )
        db_plant = _db(gt), _db(gw)
        for c in COMPENSATIONS:
            parts[c].append(peak_gains(gt, gw, *setup[c], w, db_plant))
    peaks = {c: tuple(np.concatenate([p[k] for p in parts[c]]) for k in range(4)) for c in parts}
    gains = {c: speed_gains(regs[c], jt, derates[c]) for c in COMPENSATIONS}
    inputs = _Inputs(drive, rec, notch, gains, rows, peaks)
    chart = ControlChart(
        settings.draws,
        settings.seed,
        settings.variance,
        band,
        {},
        tuple(measured),
        settings.max_unstable,
        None,
        inputs,
    )
    if check:
        return check_stability(chart, sampling)
    return _assemble(chart, None)


def check_stability(chart: ControlChart, sampling: ChartSampling | None = None) -> ControlChart:
    """``chart`` with every draw's loop checked: sampled with ``sampling``, else continuous."""
    inp = chart.inputs
    if inp is None:
        raise ValueError("this chart keeps no inputs to check")
    stable = loops_stable(
        inp.params,
        inp.drive.mechanics.damping,
        inp.drive.torque_regulator.pade_order,
        inp.gains,
        inp.rec,
        inp.notch,
        sampling,
        (inp.drive.torque_regulator.order, inp.drive.torque_regulator.damping),
    )
    method = STABILITY_CONTINUOUS if sampling is None else sampling.describe()
    return _assemble(dataclasses.replace(chart, stability=method), stable)


def _assemble(chart: ControlChart, stable: dict[str, NDArray[np.bool_]] | None) -> ControlChart:
    """Statistics per compensation over the stable draws (all draws when not checked)."""
    inp = chart.inputs
    if inp is None:
        raise ValueError("this chart keeps no inputs to assemble")
    charts: dict[str, CompensationChart] = {}
    for comp in COMPENSATIONS:
        sdb_all, tdb_all, sw_all, tw_all = inp.peaks[comp]
        sdb, tdb = sdb_all[1:], tdb_all[1:]
        ok = None if stable is None else stable[comp][1:]
        nominal_ok = None if stable is None else bool(stable[comp][0])
        use = np.ones(sdb.size, dtype=bool) if ok is None else ok
        shown = nominal_ok is not False
        ns = float(sdb_all[0]) if shown else None
        nt = float(tdb_all[0]) if shown else None
        ell: Ellipse | None = None
        cov: NDArray[np.float64] | None = None
        sp = Triple(None, ns, None)
        tp = Triple(None, nt, None)
        if np.count_nonzero(use) >= MIN_DRAWS:
            ell, cov = ellipse_of(sdb[use], tdb[use])
            hs = math.sqrt(CHI2_95_2DOF * cov[0, 0])
            ht = math.sqrt(CHI2_95_2DOF * cov[1, 1])
            sp = Triple(ell.center[0] - hs, ns, ell.center[0] + hs)
            tp = Triple(ell.center[1] - ht, nt, ell.center[1] + ht)
        inside = tuple(
            None if ell is None or cov is None else ell.contains(x, y, cov)
            for c, x, y in chart.measured
            if c == comp
        )
        fraction: float | None = None
        ci: tuple[float, float] | None = None
        if ok is not None:
            k = int(np.count_nonzero(ok))
            fraction = k / ok.size
            ci = wilson_interval(k, ok.size)
        charts[comp] = CompensationChart(
            compensation=comp,
            speed_peak_db=sp,
            torque_peak_db=tp,
            ellipse=ell,
            covariance=cov,
            speed_db=sdb,
            torque_db=tdb,
            speed_peak_rad_s=float(sw_all[0]) if shown else None,
            torque_peak_rad_s=float(tw_all[0]) if shown else None,
            measured_inside=inside,
            stable=ok,
            nominal_stable=nominal_ok,
            stable_fraction=fraction,
            stable_fraction_ci=ci,
        )
    return dataclasses.replace(chart, charts=charts)


_FIX = {
    "rec": "make the REC more robust (lower rec.output_gain, raise rec.target_damping, or "
    'rec.dynamics = "compensator")',
    "notch": "make the notch more robust (lower notch.frequency, raise "
    "notch.denominator_damping, or lower the speed-loop rates)",
}


def chart_problems(
    chart: ControlChart | None, below_floor: frozenset[str] = frozenset()
) -> tuple[list[str], list[str]]:
    """(failures, warnings) of a checked chart.

    A compensated loop whose unstable share of the draws exceeds
    ``[chart] max_unstable`` fails; the uncompensated one is a finding (a
    warning), and so is a compensation in ``below_floor``: its nominal loop at
    the configured rates already misses ``rec.damping_floor`` (a warning of
    its own), so it makes no robustness claim the chart could break; the
    sentence says it is not robust. A compensated loop within the limit whose
    interval still reaches over it is a warning: too few draws to show it.
    Failures are :class:`recgen.core.advice.Failure` (figure: the unstable share).
    """
    failures: list[str] = []
    warnings: list[str] = []
    if chart is None or chart.stability is None:
        return failures, warnings
    limit = chart.max_unstable
    for comp, ch in chart.charts.items():
        n_bad, ci = ch.unstable_draws, ch.stable_fraction_ci
        if n_bad is None or ci is None:  # not checked: check_stability sets both
            continue
        share = n_bad / chart.draws
        lo, hi = 1.0 - ci[1], 1.0 - ci[0]
        what = (
            f"control chart: {n_bad} of {chart.draws} {_LABEL[comp]} draws are unstable "
            f"({100.0 * share:.1f} %, {100 * CONFIDENCE:g} % interval {100.0 * lo:.1f} to "
            f"{100.0 * hi:.1f} %; relative variance {chart.variance:g}, {chart.stability})"
        )
        if share > limit:
            if comp == "none":
                warnings.append(
                    f"{what}, above [chart] max_unstable {limit:g}: without compensation the "
                    "drive does not hold over the drawn plants (a finding)"
                )
            elif comp in below_floor:
                warnings.append(
                    f"{what}, above [chart] max_unstable {limit:g}: the {_LABEL[comp]} loop "
                    "already misses rec.damping_floor at nominal, so the chart reports it "
                    f"(a finding) instead of failing the build: it is not robust; {_FIX[comp]}"
                )
            else:
                failures.append(
                    Failure(
                        f"{what}, above [chart] max_unstable {limit:g}: {_FIX[comp]}, or lower "
                        "[chart] variance if the plant is known better",
                        kind="chart",
                        figure=Figure("unstable share of the chart's draws", share, limit, "lower"),
                        subject={"compensation": comp},
                    )
                )
        elif comp != "none" and hi > limit:
            warnings.append(
                f"{what}: within [chart] max_unstable {limit:g}, but {chart.draws} draws cannot "
                "show it: raise [chart] draws"
            )
    return failures, warnings
