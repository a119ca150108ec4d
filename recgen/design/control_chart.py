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
  notch and REC (the closed-loop formulas of :func:`recgen.design.loops.vet_loop`,
  exact delay), evaluated for all draws at once on one frequency grid (in
  blocks, to bound memory) with a parabolic refinement of each peak.

The ellipse in the plane (speed peak, torque peak) comes from the sample
covariance: semi-axes ``sqrt(c2 lambda_i)`` with ``c2 = chi2_2(0.95) =
-2 ln 0.05 = 5.991``, angle of the major axis. The Low/Nominal/High table
(thesis tables 17-1, 17-2) gives, per peak, the nominal plant's value and
the ellipse's extent along that axis (mean +- sqrt(c2 var)); the differences
(table 17-3) are the nominal peaks minus the uncompensated one.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from recgen.chart_defaults import DEFAULT_DRAWS, DEFAULT_SEED, DEFAULT_VARIANCE
from recgen.design.delay_budget import loop_regulator
from recgen.drive import Drive, SpeedRegulator
from recgen.errors import InputError
from recgen.filters import ContinuousFilter
from recgen.models.speed_regulator import speed_gains

__all__ = [
    "DEFAULT_DRAWS",
    "DEFAULT_SEED",
    "DEFAULT_VARIANCE",
    "CHI2_95_2DOF",
    "COMPENSATIONS",
    "Ellipse",
    "Triple",
    "CompensationChart",
    "ControlChart",
    "control_chart",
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


@dataclass(frozen=True)
class Ellipse:
    """The 95 % control ellipse: centre, semi-axes (major first) and major-axis angle."""

    center: tuple[float, float]
    axes: tuple[float, float]
    angle_deg: float

    def contains(self, x: float, y: float, cov: np.ndarray) -> bool:
        """Whether ``(x, y)`` is inside (Mahalanobis distance squared <= c2)."""
        d = np.array([x - self.center[0], y - self.center[1]])
        return bool(d @ np.linalg.solve(cov, d) <= CHI2_95_2DOF)

    def to_dict(self) -> dict:
        return {"center": list(self.center), "axes": list(self.axes), "angle_deg": self.angle_deg}


@dataclass(frozen=True)
class Triple:
    """Low / nominal / high of one peak (dB)."""

    low: float
    nominal: float
    high: float

    def to_dict(self) -> dict:
        return {"low": self.low, "nominal": self.nominal, "high": self.high}


@dataclass(frozen=True, eq=False)
class CompensationChart:
    """One compensation's scatter, table row and ellipse."""

    compensation: str
    speed_peak_db: Triple
    torque_peak_db: Triple
    ellipse: Ellipse
    covariance: np.ndarray
    speed_db: np.ndarray  # per draw
    torque_db: np.ndarray
    speed_peak_rad_s: float  # nominal plant's peak frequencies
    torque_peak_rad_s: float
    measured_inside: tuple[bool, ...] = ()

    def to_dict(self) -> dict:
        return {
            "speed_peak_db": self.speed_peak_db.to_dict(),
            "torque_peak_db": self.torque_peak_db.to_dict(),
            "ellipse": self.ellipse.to_dict(),
            "nominal_speed_peak_rad_s": self.speed_peak_rad_s,
            "nominal_torque_peak_rad_s": self.torque_peak_rad_s,
            "measured_inside": list(self.measured_inside),
        }


@dataclass(frozen=True, eq=False)
class ControlChart:
    """The Monte Carlo control chart of one drive."""

    draws: int
    seed: int
    variance: float
    band_rad_s: tuple[float, float]
    charts: dict[str, CompensationChart]
    measured: tuple[tuple[str, float, float], ...] = ()

    def differences_db(self) -> dict[str, dict[str, float]]:
        """Nominal peaks minus the uncompensated ones (thesis table 17-3)."""
        base = self.charts["none"]
        return {
            c: {
                "speed_peak_db": ch.speed_peak_db.nominal - base.speed_peak_db.nominal,
                "torque_peak_db": ch.torque_peak_db.nominal - base.torque_peak_db.nominal,
            }
            for c, ch in self.charts.items()
            if c != "none"
        }

    def to_dict(self) -> dict:
        """The top-level ``control_chart`` object of design.json."""
        out = {
            "draws": self.draws,
            "seed": self.seed,
            "variance": self.variance,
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


def _refined_peak(w: np.ndarray, db: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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
    params: np.ndarray,
    damping: float,
    w: np.ndarray,
    order: int = 1,
    regulator_damping: float = 0.7,
) -> tuple[np.ndarray, np.ndarray]:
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
    gt: np.ndarray,
    gw: np.ndarray,
    reg: SpeedRegulator,
    total_inertia: float,
    compensation: str,
    filt: ContinuousFilter | None,
    derate: float,
    w: np.ndarray,
    db_plant: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Speed and torque peaks (dB) and their frequencies, one per row of ``gt``/``gw``.

    The closed loops of :func:`recgen.design.loops.vet_loop`: with
    ``D = 1 - R gt + K3 N (1 + C_o) gw``, torque reference -> shaft torque
    ``gt / D`` and speed reference -> speed ``gw (K3 N C_ref + FF) / D``.
    ``db_plant`` is ``(|gt|, |gw|)`` in dB when already known (shared by the
    compensations). Returns ``(speed_db, torque_db, speed_w, torque_w)``.
    """
    gains = speed_gains(reg, total_inertia, derate)
    s = 1j * w[None, :]
    r = np.zeros_like(w, dtype=complex)
    nn = np.ones_like(w, dtype=complex)
    if compensation == "rec":
        r = filt.frequency_response(w)
    elif compensation == "notch":
        nn = filt.frequency_response(w)
    if gains.kind == "conventional":
        c_o = gains.k1 * (1.0 / s + gains.k2)
        c_ref = c_o
    else:
        c_o = gains.k1 / s
        c_ref = c_o + gains.k2
    ff = 0.0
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


def _db(h: np.ndarray) -> np.ndarray:
    """20 log10 |h| without the square root."""
    return 10.0 * np.log10(h.real**2 + h.imag**2)


def ellipse_of(x: np.ndarray, y: np.ndarray) -> tuple[Ellipse, np.ndarray]:
    """95 % ellipse of the points (sample covariance, chi-square 2 dof) and the covariance."""
    cov = np.cov(np.vstack([x, y]), ddof=1)
    lam, vec = np.linalg.eigh(cov)
    major = vec[:, 1]
    angle = math.degrees(math.atan2(major[1], major[0]))
    if angle > 90.0:
        angle -= 180.0
    elif angle <= -90.0:
        angle += 180.0
    axes = tuple(float(math.sqrt(CHI2_95_2DOF * max(v, 0.0))) for v in lam[::-1])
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
    out = []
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


def control_chart(
    drive: Drive,
    rec: ContinuousFilter,
    notch: ContinuousFilter,
    rec_derate: float = 1.0,
    draws: int = DEFAULT_DRAWS,
    seed: int = DEFAULT_SEED,
    variance: float = DEFAULT_VARIANCE,
    regulators: dict[str, SpeedRegulator] | None = None,
    measured: tuple[tuple[str, float, float], ...] = (),
) -> ControlChart:
    """Monte Carlo control chart of ``drive`` (see the module docstring).

    ``regulators`` overrides the speed regulator per compensation (the
    thesis runs the biquad at 10/20 and the REC at 5/10, sec. 17.5).
    """
    if draws < 3:
        raise InputError(f"--draws {draws}: needs at least 3 draws for a covariance")
    mech = drive.mechanics
    tr = loop_regulator(drive)  # the continuous loops' delay (recgen.design.delay_budget)
    nominal = np.array(
        [tr.bandwidth, tr.delay, mech.stiffness, mech.motor_inertia, mech.load_inertia]
    )
    rng = np.random.default_rng(seed)
    e = rng.standard_normal((draws, len(PARAMETERS))) * math.sqrt(variance)
    params = nominal[None, :] * np.maximum(1.0 + e, 1e-3)
    regs = {c: drive.speed_regulator for c in COMPENSATIONS}
    regs.update(regulators or {})
    lo_band = 2.0 * min(r.outer for r in regs.values())
    band = (lo_band, 3.0 * mech.resonance)
    w = np.geomspace(band[0], band[1], GRID_POINTS)
    jt = mech.total_inertia
    setup = {
        c: (regs[c], jt, c, {"rec": rec, "notch": notch}.get(c), rec_derate if c == "rec" else 1.0)
        for c in COMPENSATIONS
    }
    shape = dict(order=tr.order, regulator_damping=tr.damping)
    nom = plant_responses(nominal[None, :], mech.damping, w, **shape)
    parts: dict[str, list] = {c: [] for c in COMPENSATIONS}
    for lo in range(0, draws, BLOCK):
        gt, gw = plant_responses(params[lo : lo + BLOCK], mech.damping, w, **shape)
        db_plant = _db(gt), _db(gw)
        for c in COMPENSATIONS:
            parts[c].append(peak_gains(gt, gw, *setup[c], w, db_plant)[:2])
    charts = {}
    for comp in COMPENSATIONS:
        sdb = np.concatenate([p[0] for p in parts[comp]])
        tdb = np.concatenate([p[1] for p in parts[comp]])
        ns, nt, nsw, ntw = peak_gains(*nom, *setup[comp], w)
        ell, cov = ellipse_of(sdb, tdb)
        hs = math.sqrt(CHI2_95_2DOF * cov[0, 0])
        ht = math.sqrt(CHI2_95_2DOF * cov[1, 1])
        inside = tuple(ell.contains(x, y, cov) for c, x, y in measured if c == comp)
        charts[comp] = CompensationChart(
            compensation=comp,
            speed_peak_db=Triple(ell.center[0] - hs, float(ns[0]), ell.center[0] + hs),
            torque_peak_db=Triple(ell.center[1] - ht, float(nt[0]), ell.center[1] + ht),
            ellipse=ell,
            covariance=cov,
            speed_db=sdb,
            torque_db=tdb,
            speed_peak_rad_s=float(nsw[0]),
            torque_peak_rad_s=float(ntw[0]),
            measured_inside=inside,
        )
    return ControlChart(draws, seed, variance, band, charts, tuple(measured))
