"""Sampled-data loop analysis of what the firmware runs: the stored filter at its rate.

The continuous vetting (:mod:`recgen.design.loop_vetting`) closes the speed loops
around the designed REC and notch. The drive runs them as difference
equations with quantised coefficients, sampling shaft torque and motor speed
and holding the torque reference between samples. This module closes that
loop exactly, per variant:

* the delay-free plant (torque lag and mechanics) discretised exactly with a
  zero-order hold at the base period ``T0``; the delay ``Td = k T0 + tau``
  as ``k`` whole samples (a shift register of past torque references) plus
  its fraction ``tau`` exactly (the modified z-transform: the plant sees the
  older sample for ``tau`` and the newer one for ``T0 - tau`` of each
  period), never a Pade approximation;
* the REC at ``rec.sample_time`` and the speed regulator (its proportional
  inner loop and the outer integrator by forward rectangle
  ``T z^-1 / (1 - z^-1)`` as in the thesis' simulations) at the drive's one
  speed-loop period (:attr:`recgen.core.drive.Drive.speed_sample_time`); the
  notch filters the regulator's held output at ``notch.sample_time``, as
  ``recgen simulate`` runs it (within the regulator's own update when the
  two periods are equal). When the periods differ the loop is periodic:
  it is lifted to the common frame ``lcm`` of both (base period their
  ``gcd``), and the frame's monodromy matrix gives the poles;
* the filter as stored: :meth:`recgen.fixedpoint.Implementation.quantised_sos`
  of the variant (from :func:`recgen.pipeline.discretise` and
  :func:`recgen.fixedpoint.implement`, the same objects the C is made of).

Closed-loop poles are reported as their s-plane equivalents ``log(z) / T``
(frame period). Margins are taken with the loop broken at the torque
reference (all loops closed, the plant input): gain and phase margin from
the frequency response ``L(e^{jwT})`` for a single-rate loop; for a
multi-rate loop (not time-invariant, so no frequency response) the gain
margin comes from a gain scan of the lifted loop and the phase margin is
not defined (None). Each lifted pole is put on the branch its motion within
the frame takes (:func:`lifted_poles`: a long multi-rate frame would fold a
resonance).

Beside them, on the same response up to Nyquist, the margins the field
uses (:func:`disk_margins_from_response`, :func:`delay_margin_from_response`):

* the balanced (skew 0) **disk margin** ``alpha = 1 / max_w |S - 1/2|``
  with ``S = 1 / (1 + L)`` (``S - 1/2 = (S - T) / 2``), as python-control's
  ``disk_margins(L, w, skew=0)`` defines it: the loop tolerates any
  simultaneous gain and phase change ``f`` in the disk
  ``|(f - 1) / (f + 1)| < alpha / 2``; its gain margin is
  ``20 log10((1 + alpha/2) / (1 - alpha/2))`` dB and its phase margin
  ``2 atan(alpha / 2)``;
* the **delay margin**: the least extra delay that puts a gain crossover on
  -1, the minimum over *all* gain crossovers ``w_c`` of the phase lag still
  available there (``arg L + 180 deg``, taken in [0, 360)) over ``w_c``; in
  seconds and in samples of the loop's period. The extra delay is taken as
  ``exp(-jwD)`` at the break point (exact for whole samples).

Both are None, with a note, for an unstable closed loop (no margin to
speak of) and for a multi-rate loop (no frequency response).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction
from typing import TYPE_CHECKING, Any, TypedDict

import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.typing import NDArray

from recgen.design.delay_margins import LoopGain
from recgen.design.loop_plant import Plant
from recgen.design.ltr import Roots
from recgen.models.speed_regulator import SpeedGains

if TYPE_CHECKING:
    from recgen.core.filters import ContinuousFilter

__all__ = [
    "SampledLoop",
    "LoopMatrices",
    "zoh_delay",
    "sos_state_space",
    "common_period",
    "loop_matrices",
    "monodromy",
    "lifted_poles",
    "sampled_loop",
    "continuous_margins",
    "margins_from_response",
    "delay_margin_from_response",
    "disk_margins_from_response",
    "DiskMargins",
]

#: Largest denominator tried when the two sample periods are put on one base period.
MAX_RATIO_DENOMINATOR = 16
#: Eigenvalues of the frame map under this modulus are structural zeros (not reported).
ZERO_POLE = 1e-12

#: a cascade of sections as one discrete realisation ``(a, b, c, d)`` (:func:`sos_state_space`)
_Sections = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float]


@dataclass(frozen=True)
class SampledLoop:
    """One compensation's loop as sampled, for one variant (or the design's own filter)."""

    variant: str
    frame_period_s: float
    stable: bool
    spectral_radius: float
    closed_loop_poles: tuple[complex, ...]  # s-plane equivalents, rad/s
    min_resonant_damping: float | None
    gain_margin_db: float | None
    phase_margin_deg: float | None
    notes: tuple[str, ...] = ()
    #: balanced disk margin alpha and its gain (dB) and phase (deg) margins
    disk_margin: float | None = None
    disk_gain_margin_db: float | None = None
    disk_phase_margin_deg: float | None = None
    #: least extra delay (s, and in samples of the frame period) that destabilises
    delay_margin_s: float | None = None
    delay_margin_crossover_rad_s: float | None = None

    @property
    def delay_margin_samples(self) -> float | None:
        """The delay margin in samples of the loop's (frame) period."""
        if self.delay_margin_s is None:
            return None
        return self.delay_margin_s / self.frame_period_s

    def to_dict(self) -> dict[str, Any]:
        """The ``loops[].sampled.<variant>`` entry of design.json."""
        return {
            "stable": self.stable,
            "frame_period_s": self.frame_period_s,
            "spectral_radius": self.spectral_radius,
            "closed_loop_poles": [[p.real, p.imag] for p in self.closed_loop_poles],
            "min_resonant_damping": self.min_resonant_damping,
            "gain_margin_db": self.gain_margin_db,
            "phase_margin_deg": self.phase_margin_deg,
            "disk_margin": self.disk_margin,
            "disk_gain_margin_db": self.disk_gain_margin_db,
            "disk_phase_margin_deg": self.disk_phase_margin_deg,
            "delay_margin_s": self.delay_margin_s,
            "delay_margin_samples": self.delay_margin_samples,
            "delay_margin_crossover_rad_s": self.delay_margin_crossover_rad_s,
            "notes": list(self.notes),
        }


def zoh_delay(
    a: NDArray[np.float64], b: NDArray[np.float64], t: float, delay: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], int, float]:
    """Exact ZOH discretisation with a delay: ``x+ = phi x + g_new u[n-k] + g_old u[n-k-1]``.

    ``delay = k t + tau`` with ``0 <= tau < t``. Over one period the input is
    ``u[n-k-1]`` for the first ``tau`` and ``u[n-k]`` for the rest, so
    ``g_new = int_0^{t-tau} e^{a s} ds b`` and
    ``g_old = e^{a (t-tau)} int_0^tau e^{a s} ds b``. Returns
    ``(phi, g_new, g_old, k, tau)``.
    """
    n = a.shape[0]
    k = int(math.floor(delay / t + 1e-9))
    tau = delay - k * t
    if tau < 1e-12 * t:
        tau = 0.0

    def expm_pair(h: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        m = np.zeros((n + 1, n + 1))
        m[:n, :n] = a * h
        m[:n, n] = b * h
        e = scipy.linalg.expm(m)
        return e[:n, :n], e[:n, n]

    phi, _ = expm_pair(t)
    phi_new, g_new = expm_pair(t - tau)
    if tau == 0.0:
        g_old = np.zeros(n)
    else:
        _, g_tau = expm_pair(tau)
        g_old = phi_new @ g_tau
    return phi, g_new, g_old, k, tau


def sos_state_space(sos: NDArray[np.float64]) -> _Sections:
    """Discrete ``(a, b, c, d)`` of a cascade of sections ``[b0 b1 b2 1 a1 a2]``.

    Each section in transposed direct form (``y = b0 u + s1``,
    ``s1+ = b1 u - a1 y + s2``, ``s2+ = b2 u - a2 y``); the transfer function
    is that of the rows, whatever structure the C uses.
    """
    rows = np.atleast_2d(np.asarray(sos, dtype=float))
    n = 2 * rows.shape[0]
    a = np.zeros((n, n))
    b = np.zeros(n)
    c_out = np.zeros(n)  # the chain's output so far: c_out x + d_out u
    d_out = 1.0
    for i, (b0, b1, b2, a0, a1, a2) in enumerate(rows):
        b0, b1, b2, a1, a2 = b0 / a0, b1 / a0, b2 / a0, a1 / a0, a2 / a0
        sl = slice(2 * i, 2 * i + 2)
        ak = np.array([[-a1, 1.0], [-a2, 0.0]])
        bk = np.array([b1 - a1 * b0, b2 - a2 * b0])
        ck = np.array([1.0, 0.0])
        # section input u_k = c_out x + d_out u
        a[sl, :] += np.outer(bk, c_out)
        a[sl, sl] += ak
        b[sl] = bk * d_out
        c_out = b0 * c_out
        c_out[sl] += ck
        d_out *= b0
    return a, b, c_out, d_out


def common_period(t_rec: float | None, t_speed: float) -> tuple[float, int, int, str | None]:
    """Base period and update strides ``(t0, every_rec, every_speed, note)``.

    Both periods must be integer multiples of the base ``t0``; the ratio is
    taken as the nearest fraction with a denominator up to
    :data:`MAX_RATIO_DENOMINATOR`. When that is off by more than 1e-6, the
    speed period is rounded to a whole number of REC periods and the note
    says so.
    """
    if t_rec is None:
        return t_speed, 1, 1, None
    ratio = Fraction(t_speed / t_rec).limit_denominator(MAX_RATIO_DENOMINATOR)
    note = None
    if abs(float(ratio) * t_rec - t_speed) > 1e-6 * t_speed:
        ratio = Fraction(max(1, round(t_speed / t_rec)))
        note = (
            f"speed regulator period {t_speed:g} s is not commensurate with the REC period "
            f"{t_rec:g} s: analysed as {int(ratio)} REC periods"
        )
    p, q = ratio.numerator, ratio.denominator
    # t_speed = (p/q) t_rec; base t0 = t_rec / q; REC every q ticks, speed every p ticks
    return t_rec / q, q, p, note


@dataclass(frozen=True, eq=False)
class LoopMatrices:
    """Per-tick maps of the sampled loop broken at the torque reference.

    At tick ``j`` of the frame: ``X+ = a[j] X + b[j] v_in``, ``v_out = c[j] X``;
    the loop closes with ``v_in = kappa v_out`` (``kappa = 1`` nominal).
    """

    a: tuple[NDArray[np.float64], ...]
    b: tuple[NDArray[np.float64], ...]
    c: tuple[NDArray[np.float64], ...]
    t0: float
    notes: tuple[str, ...]

    @property
    def frame_period(self) -> float:
        return self.t0 * len(self.a)


@dataclass(frozen=True)
class _StateLayout:
    """Where each block sits in the loop's state vector (sizes, then first indices)."""

    n: int  # the whole state
    n_p: int  # plant
    n_buf: int  # delay line: v[n-1] .. v[n-n_buf]
    n_n: int  # notch states
    ip: int  # plant
    ib: int  # delay line
    ir: int  # REC states, then its held output
    io: int  # outer integrator
    inn: int  # notch states
    ihs: int  # held speed-regulator output (the torque reference)
    ireg: int  # the regulator's held output a notch at its own rate samples


def _state_layout(
    n_p: int, k: int, tau: float, rec: _Sections | None, notch: _Sections | None, own_notch: bool
) -> _StateLayout:
    """Lay the blocks out: plant, delay line, REC, integrator, notch, held outputs."""
    n_buf = k + (1 if tau > 0.0 else 0)  # v[n-1] .. v[n-n_buf]
    n_r = 0 if rec is None else rec[0].shape[0] + 1  # states + held output
    n_n = 0 if notch is None else notch[0].shape[0]
    n_reg = 1 if own_notch else 0  # the regulator's held output the notch samples
    n = n_p + n_buf + n_r + 1 + n_n + 1 + n_reg  # ... integrator, notch, held speed output
    ip, ib, ir = 0, n_p, n_p + n_buf
    io = ir + n_r
    inn = io + 1
    ihs = inn + n_n
    ireg = ihs + 1
    return _StateLayout(n, n_p, n_buf, n_n, ip, ib, ir, io, inn, ihs, ireg)


def _rec_rows(
    a: NDArray[np.float64], rec: _Sections, ir: int, tau_s: NDArray[np.float64], update: bool
) -> int:
    """The REC's rows of one tick (it updates or holds); returns its held output's row."""
    ar, br, cr, dr = rec
    nr = ar.shape[0]
    xr = slice(ir, ir + nr)
    held_r: int = ir + nr
    if update:
        a[xr, xr] = ar
        a[xr, :] += np.outer(br, tau_s)
        row = dr * tau_s
        row[xr] += cr
        a[held_r, :] = row
    else:
        a[xr, xr] = np.eye(nr)
        a[held_r, held_r] = 1.0
    return held_r


def _regulator_rows(
    a: NDArray[np.float64],
    lay: _StateLayout,
    gains: SpeedGains,
    t_speed: float,
    w_m: NDArray[np.float64],
    d_w: float,
    notch: _Sections | None,
) -> None:
    """The speed regulator's rows on its update tick, the notch (if any) at its output."""
    u_o = np.zeros(lay.n)
    u_o[lay.io] = gains.k1
    u_o += d_w * w_m
    a[lay.io, :] = -t_speed * w_m
    a[lay.io, lay.io] += 1.0
    e_in = gains.k3 * (u_o - w_m)
    if notch is not None:
        an, bn, cn, dn = notch
        xn = slice(lay.inn, lay.inn + lay.n_n)
        a[xn, xn] = an
        a[xn, :] += np.outer(bn, e_in)
        row = dn * e_in
        row[xn] += cn
        a[lay.ihs, :] = row
    else:
        a[lay.ihs, :] = e_in


def _regulator_hold_rows(a: NDArray[np.float64], lay: _StateLayout) -> None:
    """Between its updates the regulator, its notch and its output hold."""
    a[lay.io, lay.io] = 1.0
    if lay.n_n:
        a[lay.inn : lay.inn + lay.n_n, lay.inn : lay.inn + lay.n_n] = np.eye(lay.n_n)
    a[lay.ihs, lay.ihs] = 1.0


def _plant_rows(
    a: NDArray[np.float64],
    lay: _StateLayout,
    phi: NDArray[np.float64],
    g_new: NDArray[np.float64],
    g_old: NDArray[np.float64],
    k: int,
    tau: float,
) -> NDArray[np.float64]:
    """The plant and its delay line, driven by ``v_in``; returns the tick's ``b``."""
    ip, ib, n_p, n_buf = lay.ip, lay.ib, lay.n_p, lay.n_buf
    b = np.zeros(lay.n)
    a[ip : ip + n_p, ip : ip + n_p] = phi
    if k == 0:
        b[ip : ip + n_p] += g_new
    else:
        a[ip : ip + n_p, ib + k - 1] += g_new
    if tau > 0.0:
        a[ip : ip + n_p, ib + k] += g_old
    if n_buf:
        b[ib] = 1.0
        for i in range(1, n_buf):
            a[ib + i, ib + i - 1] = 1.0
    return b


def _frame_notes(
    note: str | None, own_notch: bool, frame: int, every_r: int, t0: float, t_speed: float
) -> tuple[str, ...]:
    """What the reader should know: a rounded rate ratio, a lifted multi-rate frame."""
    notes: tuple[str, ...] = (note.replace("REC", "notch") if own_notch else note,) if note else ()
    if frame > 1:
        notes += (
            f"multi-rate: {'notch' if own_notch else 'REC'} every {every_r * t0:g} s, "
            f"speed regulator every {t_speed:g} s, lifted to a {frame * t0:g} s frame",
        )
    return notes


def loop_matrices(
    plant: Plant,
    gains: SpeedGains,
    speed_period: float,
    rec_sos: NDArray[np.float64] | None = None,
    rec_period: float | None = None,
    notch_sos: NDArray[np.float64] | None = None,
    notch_period: float | None = None,
) -> LoopMatrices:
    """Assemble the sampled loop (speed loops closed) on its base period.

    ``rec_sos`` (pu shaft torque -> pu correction added to the torque
    reference) runs every ``rec_period``; the speed regulator every
    ``speed_period``, with ``notch_sos`` at its output every ``notch_period``
    (None: with the regulator). Signals are sampled at the update instants
    and held until the next one; ``plant.delay`` is the plant delay of
    :mod:`recgen.design.delay_budget` (torque path plus computation delay):
    the hold is modelled here exactly, never added to it.
    """
    own_notch = (
        notch_sos is not None
        and notch_period is not None
        and abs(notch_period - speed_period) > 1e-9 * speed_period
    )
    if own_notch and rec_sos is not None:
        raise ValueError("a REC and a notch at its own rate in one loop are not modelled")
    t_fast = rec_period if rec_sos is not None else (notch_period if own_notch else None)
    t0, every_r, every_s, note = common_period(t_fast, speed_period)
    t_speed = t0 * every_s
    frame = every_r * every_s // math.gcd(every_r, every_s)
    phi, g_new, g_old, k, tau = zoh_delay(plant.a, plant.b, t0, plant.delay)
    rec = None if rec_sos is None else sos_state_space(rec_sos)
    notch = None if notch_sos is None else sos_state_space(notch_sos)
    lay = _state_layout(plant.a.shape[0], k, tau, rec, notch, own_notch)
    tau_s = np.zeros(lay.n)
    tau_s[lay.ip : lay.ip + lay.n_p] = plant.c_tau
    w_m = np.zeros(lay.n)
    w_m[lay.ip : lay.ip + lay.n_p] = plant.c_w
    d_w = -gains.k1 * gains.k2 if gains.kind == "conventional" else 0.0
    mats_a: list[NDArray[np.float64]] = []
    mats_b: list[NDArray[np.float64]] = []
    mats_c: list[NDArray[np.float64]] = []
    for j in range(frame):
        a = np.zeros((lay.n, lay.n))
        v = np.zeros(lay.n)  # v_out over the state (the new held outputs)
        if rec is not None:
            held_r = _rec_rows(a, rec, lay.ir, tau_s, j % every_r == 0)
            v += a[held_r, :]
        if own_notch and notch is not None:
            _own_rate_notch(
                a, j, every_r, every_s, gains, t_speed, w_m, d_w, notch, lay.io, lay.inn, lay.ireg
            )
        elif j % every_s == 0:
            _regulator_rows(a, lay, gains, t_speed, w_m, d_w, notch)
        else:
            _regulator_hold_rows(a, lay)
        v += a[lay.ihs, :]
        mats_b.append(_plant_rows(a, lay, phi, g_new, g_old, k, tau))
        mats_a.append(a)
        mats_c.append(v)
    notes = _frame_notes(note, own_notch, frame, every_r, t0, t_speed)
    return LoopMatrices(tuple(mats_a), tuple(mats_b), tuple(mats_c), t0, notes)


def _own_rate_notch(
    a: NDArray[np.float64],
    j: int,
    every_n: int,
    every_s: int,
    gains: SpeedGains,
    t_speed: float,
    w_m: NDArray[np.float64],
    d_w: float,
    notch: _Sections,
    io: int,
    inn: int,
    ireg: int,
) -> None:
    """Rows of tick ``j`` for a notch at its own rate on the regulator's held output.

    As ``recgen simulate`` runs it: the regulator updates every ``every_s``
    ticks and holds its output (row ``ireg``); the notch samples that held
    output every ``every_n`` ticks (the new one when both update on the same
    tick) and holds its own output (row ``ireg - 1``), the torque reference.
    """
    ihs = ireg - 1
    an, bn, cn, dn = notch
    nn = an.shape[0]
    xn = slice(inn, inn + nn)
    if j % every_s == 0:
        u_o = np.zeros(a.shape[0])
        u_o[io] = gains.k1
        u_o += d_w * w_m
        a[io, :] = -t_speed * w_m
        a[io, io] += 1.0
        e_in = gains.k3 * (u_o - w_m)
        a[ireg, :] = e_in
    else:
        a[io, io] = 1.0
        e_in = np.zeros(a.shape[0])
        e_in[ireg] = 1.0
        a[ireg, ireg] = 1.0
    if j % every_n == 0:
        a[xn, xn] = an
        a[xn, :] += np.outer(bn, e_in)
        row = dn * e_in
        row[xn] += cn
        a[ihs, :] = row
    else:
        a[xn, xn] = np.eye(nn)
        a[ihs, ihs] = 1.0


def monodromy(m: LoopMatrices, kappa: float = 1.0) -> NDArray[np.float64]:
    """The closed loop's map over one frame, with ``kappa`` in the loop."""
    out = np.eye(m.a[0].shape[0])
    for a, b, c in zip(m.a, m.b, m.c, strict=True):
        out = (a + kappa * np.outer(b, c)) @ out
    return out


def lifted_poles(m: LoopMatrices) -> tuple[Roots, NDArray[np.complex128]]:
    """(frame eigenvalues z, s-plane poles) of the closed loop, each pole on its own branch.

    ``log(z) / T`` is defined only modulo ``2 pi j / T``: a multi-rate loop's
    frame is long (180 Hz against 1 ms: 50 ms, Nyquist 63 rad/s), so the
    principal branch would fold a 140 rad/s resonance to 45 rad/s and report
    the damping of a pole that is not there. Each eigenvector is carried
    through the frame tick by tick instead; the phase it turns
    (``arg x_j^H x_(j+1)`` summed, each step far below pi) fixes the branch.
    """
    maps = [a + np.outer(b, c) for a, b, c in zip(m.a, m.b, m.c, strict=True)]
    mono = np.eye(maps[0].shape[0])
    for a in maps:
        mono = a @ mono
    z, x = np.linalg.eig(mono)
    keep = np.abs(z) > ZERO_POLE
    z, x = z[keep], x[:, keep].astype(complex)
    period = m.frame_period
    poles: NDArray[np.complex128] = np.log(z.astype(complex)) / period
    if len(maps) > 1 and z.size:
        turn = np.zeros(z.size)
        for a in maps:
            nxt = a @ x
            turn += np.angle(np.sum(x.conj() * nxt, axis=0))
            x = nxt
        branch = np.round((turn - np.angle(z)) / (2.0 * math.pi))
        poles = poles + 2j * math.pi * branch / period
    return z, poles


def _s_plane(z: Roots, period: float) -> NDArray[np.complex128]:
    z = z[np.abs(z) > ZERO_POLE]
    s: NDArray[np.complex128] = np.log(z.astype(complex)) / period
    return s


def _sort(p: NDArray[np.complex128]) -> tuple[complex, ...]:
    p = np.where(np.abs(p.imag) < 1e-9 * np.maximum(np.abs(p), 1.0), p.real + 0j, p)
    order = np.lexsort((p.imag, np.round(np.abs(p), 9)))
    return tuple(complex(x) for x in p[order])


def resonance_grid(w: NDArray[np.float64], poles_s: Roots, w_max: float) -> NDArray[np.float64]:
    """``w`` plus dense points around each lightly damped pole (sharp crossings are not missed)."""
    extra: list[NDArray[np.float64]] = []
    for p in poles_s:
        wn = abs(p)
        if p.imag <= 0.0 or wn <= 0.0 or wn >= w_max:
            continue
        zeta = max(-p.real / wn, 1e-6)
        extra.append(p.imag * (1.0 + np.linspace(-6.0, 6.0, 60) * min(zeta, 0.1)))
    out = np.concatenate([w, *extra]) if extra else w
    grid: NDArray[np.float64] = np.unique(out[(out > 0.0) & (out < w_max)])
    return grid


def margins_from_response(
    w: NDArray[np.float64], loop: LoopGain
) -> tuple[float | None, float | None]:
    """(gain margin dB closest to 0 dB, smallest phase margin deg) of a loop ``L(jw)``.

    ``loop`` maps frequencies to ``L``. Phase crossovers (``L`` crossing the
    negative real axis) and gain crossovers (``|L|`` crossing 1) are
    bracketed on the grid ``w`` and refined by bisection; the gain margin is
    ``-20 log10 |L|`` at the phase crossover nearest 0 dB, the phase margin
    ``180 - |arg L|`` at the worst gain crossover.
    """

    def quiet(ww: NDArray[np.float64]) -> NDArray[np.complex128]:
        with np.errstate(divide="ignore", invalid="ignore"):
            return loop(ww)  # a bisection may land on an undamped pole exactly

    h = quiet(w)

    def refine(
        f: Callable[[NDArray[np.complex128]], NDArray[np.float64]], idx: NDArray[np.intp]
    ) -> NDArray[np.complex128]:
        """L at the crossings of ``f(L) = 0`` bracketed by w[idx], w[idx+1] (all at once)."""
        lo, hi = w[idx].copy(), w[idx + 1].copy()
        flo = f(h[idx])
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            fm = f(quiet(mid))
            same = (fm < 0.0) == (flo < 0.0)
            lo, flo, hi = np.where(same, mid, lo), np.where(same, fm, flo), np.where(same, hi, mid)
        return quiet(0.5 * (lo + hi))

    gm: float | None = None
    im = h.imag
    idx = np.nonzero(np.sign(im[:-1]) * np.sign(im[1:]) < 0)[0]
    if idx.size:
        x = refine(lambda v: v.imag, idx)
        # Im L also changes sign through an undamped pole (L infinite): not a crossover
        x = x[np.isfinite(x) & (np.abs(x) < 1e6) & (x.real < 0.0)]
        if x.size:
            g = -20.0 * np.log10(np.abs(x))
            gm = float(g[np.argmin(np.abs(g))])
    pm: float | None = None
    mag = np.abs(h)
    idx = np.nonzero((mag[:-1] - 1.0) * (mag[1:] - 1.0) < 0)[0]
    if idx.size:
        x = refine(lambda v: np.abs(v) - 1.0, idx)
        x = x[np.isfinite(x)]
        if x.size:
            pm = float(np.min(180.0 - np.abs(np.degrees(np.angle(x)))))
    return gm, pm


def _bisect_crossings(
    w: NDArray[np.float64],
    loop: LoopGain,
    f: Callable[[NDArray[np.complex128]], NDArray[np.float64]],
    h: NDArray[np.complex128] | None = None,
) -> NDArray[np.float64]:
    """Frequencies where ``f(L(w))`` changes sign on the grid, refined by bisection."""
    v = f(loop(w) if h is None else h)
    idx = np.nonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0)[0]
    lo, hi = w[idx].copy(), w[idx + 1].copy()
    flo = v[idx]
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        fm = f(loop(mid))
        same = (fm < 0.0) == (flo < 0.0)
        lo, flo, hi = np.where(same, mid, lo), np.where(same, fm, flo), np.where(same, hi, mid)
    mid_points: NDArray[np.float64] = 0.5 * (lo + hi)
    return mid_points


def delay_margin_from_response(
    w: NDArray[np.float64], loop: LoopGain, h: NDArray[np.complex128] | None = None
) -> tuple[float | None, float | None]:
    """(least destabilising extra delay s, the gain crossover it acts at rad/s) of ``L(jw)``.

    Every gain crossover ``w_c`` (``|L|`` through 1 on the grid ``w``,
    refined by bisection) is rotated onto -1 by the extra lag
    ``phi_c = (arg L(w_c) + pi) mod 2 pi``, i.e. by the delay ``phi_c / w_c``;
    the margin is the least of these. (None, None) without a crossover:
    no delay destabilises the loop through the gain crossover test. ``h``:
    ``L`` on ``w`` if already evaluated.
    """

    def quiet(ww: NDArray[np.float64]) -> NDArray[np.complex128]:
        with np.errstate(divide="ignore", invalid="ignore"):
            return loop(ww)

    wc = _bisect_crossings(w, quiet, lambda v: np.abs(v) - 1.0, h)
    hc = quiet(wc)
    keep = np.isfinite(hc) & (np.abs(np.abs(hc) - 1.0) < 1e-3)  # not a pole passed through
    wc, hc = wc[keep], hc[keep]
    if wc.size == 0:
        return None, None
    lag = np.mod(np.angle(hc) + np.pi, 2.0 * np.pi)
    d = lag / wc
    i = int(np.argmin(d))
    return float(d[i]), float(wc[i])


@dataclass(frozen=True)
class DiskMargins:
    """Balanced (skew 0) disk margin ``alpha`` and where it is least, with its gain/phase."""

    alpha: float
    frequency_rad_s: float
    gain_margin_db: float  # inf when alpha >= 2
    phase_margin_deg: float


def disk_margins_from_response(
    w: NDArray[np.float64], loop: LoopGain, h: NDArray[np.complex128] | None = None
) -> DiskMargins:
    """The skew-0 disk margin of a loop ``L(jw)`` (python-control's definition), refined.

    ``alpha = 1 / max_w |S - 1/2|``, ``S = 1 / (1 + L)``; the grid maximum is
    refined by a bounded search between its neighbours. Gain margin
    ``20 log10((1 + a) / (1 - a))`` and phase margin ``2 atan(a)`` with
    ``a = alpha / 2`` (the real-axis and unit-circle intercepts of the
    disk; python-control returns 90 deg and inf dB from ``alpha = 2`` up).
    Meaningful only for a stable closed loop. ``h``: ``L`` on ``w`` if
    already evaluated.
    """

    def dist(
        ww: NDArray[np.float64], hh: NDArray[np.complex128] | None = None
    ) -> NDArray[np.float64]:
        with np.errstate(divide="ignore", invalid="ignore"):
            v = np.abs(1.0 / (1.0 + (loop(ww) if hh is None else hh)) - 0.5)
        d: NDArray[np.float64] = np.where(np.isfinite(v), v, np.inf)
        return d

    v = dist(w, h)
    i = int(np.argmax(v))
    peak, at = float(v[i]), float(w[i])
    if math.isfinite(peak) and 0 < i < w.size - 1:
        res = scipy.optimize.minimize_scalar(
            lambda x: -float(dist(np.array([x]))[0]),
            bounds=(float(w[i - 1]), float(w[i + 1])),
            method="bounded",
            options={"xatol": 1e-10 * float(w[i])},
        )
        if -res.fun > peak:
            peak, at = float(-res.fun), float(res.x)
    alpha = 0.0 if not math.isfinite(peak) else 1.0 / peak
    a = 0.5 * alpha
    gm = 20.0 * math.log10((1.0 + a) / (1.0 - a)) if a < 1.0 else math.inf
    pm = math.degrees(2.0 * math.atan(a)) if a < 1.0 else 90.0
    return DiskMargins(alpha, at, gm, pm)


def _response(
    a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64]
) -> Callable[[NDArray[np.complex128]], NDArray[np.complex128]]:
    """A function ``z -> c (zI - a)^-1 b`` (modal sums when well conditioned, else solves)."""
    lam, v = np.linalg.eig(a)
    if np.linalg.cond(v) < 1e8:
        res = (c @ v) * np.linalg.solve(v, b.astype(complex))

        def modal(z: NDArray[np.complex128]) -> NDArray[np.complex128]:
            h: NDArray[np.complex128] = (1.0 / (z[:, None] - lam[None, :])) @ res
            return h

        return modal
    # Defective (a delay line's repeated pole at 0): the complex Schur form a = U T U^H is
    # unitary, so (zI - T) x = U^H b by back-substitution is as exact as a dense solve and
    # costs n^2 per frequency instead of n^3 (a 100 ms delay at 1 ms: n > 100, 59 s -> s).
    t, u = scipy.linalg.schur(a.astype(complex), output="complex")
    rhs = u.conj().T @ b.astype(complex).reshape(-1)
    diag = np.diag(t)
    n = a.shape[0]

    def solve(z: NDArray[np.complex128]) -> NDArray[np.complex128]:
        x = np.empty((z.size, n), dtype=complex)
        for k in range(n - 1, -1, -1):
            acc = rhs[k] + x[:, k + 1 :] @ t[k, k + 1 :]
            x[:, k] = acc / (z - diag[k])
        h: NDArray[np.complex128] = (x @ u.T) @ c
        return h

    return solve


def _scan_gain_margin(m: LoopMatrices) -> float | None:
    """Gain margin (dB) of a lifted loop by scanning kappa up and down from 1."""

    def unstable(db: float) -> bool:
        ev = np.linalg.eigvals(monodromy(m, 10.0 ** (db / 20.0)))
        return bool(np.max(np.abs(ev)) >= 1.0)

    best: float | None = None
    for sign in (1.0, -1.0):
        grid = sign * np.linspace(0.0, 40.0, 81)
        for lo, hi in zip(grid[:-1], grid[1:], strict=True):
            if unstable(hi):
                for _ in range(24):
                    mid = 0.5 * (lo + hi)
                    lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
                g = 0.5 * (lo + hi)
                if best is None or abs(g) < abs(best):
                    best = g
                break
    return best


def sampled_loop(
    variant: str,
    plant: Plant,
    gains: SpeedGains,
    speed_period: float,
    band: tuple[float, float],
    rec_sos: NDArray[np.float64] | None = None,
    rec_period: float | None = None,
    notch_sos: NDArray[np.float64] | None = None,
    margins: bool = True,
    notch_period: float | None = None,
) -> SampledLoop:
    """Poles, damping and (unless ``margins`` is False) margins of one sampled loop."""
    m = loop_matrices(plant, gains, speed_period, rec_sos, rec_period, notch_sos, notch_period)
    period = m.frame_period
    z, s_poles = lifted_poles(m)
    radius = float(np.max(np.abs(z))) if z.size else 0.0
    poles = _sort(s_poles)
    pairs = [-p.real / abs(p) for p in poles if p.imag > 0.0 and band[0] <= abs(p) <= band[1]]
    notes = list(m.notes)
    gm: float | None = None
    pm: float | None = None
    field: _FieldMargins = {}
    if not margins:
        pass
    elif len(m.a) == 1:
        nyq = math.pi / period
        a, b, c = m.a[0], m.b[0], m.c[0]
        w = resonance_grid(
            np.geomspace(1e-4 * nyq, nyq * (1.0 - 1e-9), 3000),
            _s_plane(np.linalg.eigvals(a), period),
            nyq,
        )
        resp = _response(a, b, c)

        def loop(ww: NDArray[np.float64]) -> NDArray[np.complex128]:
            return -resp(np.exp(1j * ww * period))

        gm, pm = margins_from_response(w, loop)
        if radius < 1.0:
            field = _field_margins(resonance_grid(w, np.array(poles), nyq), loop)
            if field.get("delay_margin_s") is None:
                notes.append("no gain crossover below Nyquist: no finite delay margin")
        else:
            notes.append("closed loop unstable: no disk or delay margin")
    else:
        gm, pm = _scan_gain_margin(m), None
        notes.append("phase margin undefined for a periodically time-varying loop")
        notes.append("disk and delay margins undefined for a periodically time-varying loop")
    return SampledLoop(
        variant=variant,
        frame_period_s=period,
        stable=radius < 1.0,
        spectral_radius=radius,
        closed_loop_poles=poles,
        min_resonant_damping=min(pairs) if pairs else None,
        gain_margin_db=gm,
        phase_margin_deg=pm,
        notes=tuple(notes),
        **field,
    )


class _FieldMargins(TypedDict, total=False):
    """The disk and delay margin fields of :class:`SampledLoop` (none for a multi-rate loop)."""

    disk_margin: float
    disk_gain_margin_db: float
    disk_phase_margin_deg: float
    delay_margin_s: float | None
    delay_margin_crossover_rad_s: float | None


def _field_margins(w: NDArray[np.float64], loop: LoopGain) -> _FieldMargins:
    """Disk and delay margins of a stable single-rate loop, as SampledLoop fields."""
    with np.errstate(divide="ignore", invalid="ignore"):
        h = loop(w)  # once for both
    disk = disk_margins_from_response(w, loop, h)
    delay, at = delay_margin_from_response(w, loop, h)
    return {
        "disk_margin": disk.alpha,
        "disk_gain_margin_db": disk.gain_margin_db,
        "disk_phase_margin_deg": disk.phase_margin_deg,
        "delay_margin_s": delay,
        "delay_margin_crossover_rad_s": at,
    }


def continuous_margins(
    plant: Plant,
    gains: SpeedGains,
    rec: ContinuousFilter | None = None,
    notch: ContinuousFilter | None = None,
    w_max: float = 1e4,
) -> tuple[float | None, float | None]:
    """Margins of the continuous loop at the same break point (torque reference), exact delay.

    ``L = -e^{-jw Td} [R G_tau - K3 N (1 + C_o) G_w]`` with every speed loop
    closed; ``rec`` and ``notch`` are :class:`~recgen.core.filters.ContinuousFilter`
    or None. The counterpart of :func:`sampled_loop`'s margins.
    """
    poles = [*np.linalg.eigvals(plant.a)]
    for f in (rec, notch):
        if f is not None:
            poles += list(f.poles)
    w = resonance_grid(np.geomspace(1e-2, w_max, 6000), np.array(poles, dtype=complex), w_max)

    def loop(ww: NDArray[np.float64]) -> NDArray[np.complex128]:
        g_tau, g_w = plant.response(ww)
        dly = np.exp(-1j * ww * plant.delay)
        r = rec.frequency_response(ww) if rec is not None else 0.0
        nn = notch.frequency_response(ww) if notch is not None else 1.0
        s = 1j * ww
        if gains.kind == "conventional":
            c_o = gains.k1 * (1.0 / s + gains.k2)
        else:
            c_o = gains.k1 / s
        return -dly * (r * g_tau - gains.k3 * nn * (1.0 + c_o) * g_w)

    return margins_from_response(w, loop)
