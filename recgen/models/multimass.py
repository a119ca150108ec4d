"""Multiple spring-mass drivetrains (thesis ch. 10, 11): modes, responses, reduction.

A :class:`recgen.core.drive.MultiMass` holds per-unit inertias and springs already
reflected to the motor side (inertia 0 is the motor), joined as a chain or a
tree. This module builds the inertia, spring and damping matrices, the natural
frequencies ``det(K - w^2 J) = 0`` and mode shapes, a named state-space model
(applied and load torque in; shaft torques, motor speed and every inertia
speed out), frequency responses, and the equivalent two-inertia model that the
REC is designed on.

Mode selection rule (the mill's 15.42 Hz mode is invisible at the motor): a
mode is *visible at the motor* when the share of its modal kinetic energy in
the motor inertia, ``J_0 v_0^2 / (v' J v)``, is at least
:data:`MOTOR_VISIBILITY` (0.1 %). ``MultiMass.mode = n`` picks the n-th
non-rigid mode visible at the motor (the others are not counted): the motor
hardly excites or sees them, so neither a speed loop nor a motor-shaft REC
can act on them. The anti-resonance matched is the zero of applied torque ->
motor speed between the previous visible mode (or 0) and the chosen one, in
the motor-speed receptance ``sum_i v_i0^2 / (w_i^2 - w^2)`` summed over all
modes except the invisible ones lying between those two. An exactly invisible mode (symmetric roll
sets beating against each other) has ``v_i0 = 0`` and cancels against a zero
at its own frequency, so this is then the exact zero of the full system; a
barely visible one (an asymmetric tree) leaves a near pole-zero pair that the
two-inertia model could not represent anyway, and dropping it keeps the
zero of the dominant dynamics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.typing import ArrayLike, NDArray

from recgen.core.drive import MultiMass, TwoInertia
from recgen.core.errors import InputError

__all__ = [
    "MOTOR_VISIBILITY",
    "ModalAnalysis",
    "reflect",
    "validate",
    "inertia_names",
    "spring_names",
    "incidence_matrix",
    "inertia_matrix",
    "stiffness_matrix",
    "damping_matrix",
    "natural_frequencies",
    "mode_shapes",
    "modal_analysis",
    "motor_speed_zeros",
    "state_space",
    "frequency_responses",
    "selected_mode",
    "equivalent_two_inertia",
]

#: Least share of a mode's kinetic energy in the motor for the mode to count as visible there.
MOTOR_VISIBILITY = 1e-3

#: Locked-motor modes coupling less than this (relative) to the motor are exact cancellations.
_EXACT_CANCELLATION = 1e-9

#: Relative gap under which two natural frequencies are treated as one (degenerate) mode.
_SAME_FREQUENCY = 1e-9


def reflect(value: float, gear_ratio: float) -> float:
    """Reflect a load-side J, K or L to the motor: times ``1 / GR^2`` (GR = motor/load speed)."""
    if not (math.isfinite(gear_ratio) and gear_ratio > 0.0):
        raise InputError(f"gear_ratio: expected a positive finite number, got {gear_ratio!r}")
    return value / gear_ratio**2


def _finite_positive(value: float, field: str) -> None:
    """Refuse a value that is not a positive finite number, naming its field."""
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
        raise InputError(f"{field}: expected a positive finite number, got {value!r}")


def _validate_springs(mm: MultiMass, n: int) -> None:
    """Refuse a spring that does not join two of the ``n`` inertias with a real K and L."""
    if not mm.springs:
        raise InputError("multimass.springs: need at least one spring")
    for k, spring in enumerate(mm.springs):
        for end in ("a", "b"):
            idx = getattr(spring, end)
            if not (isinstance(idx, int) and 0 <= idx < n):
                raise InputError(
                    f"multimass.springs[{k}].{end}: expected an inertia index 0..{n - 1}, "
                    f"got {idx!r}"
                )
        if spring.a == spring.b:
            raise InputError(f"multimass.springs[{k}]: a spring must join two different inertias")
        _finite_positive(spring.stiffness, f"multimass.springs[{k}].stiffness")
        if not (math.isfinite(spring.damping) and spring.damping >= 0.0):
            raise InputError(
                f"multimass.springs[{k}].damping: expected a finite number >= 0, "
                f"got {spring.damping!r}"
            )


def _check_connected(mm: MultiMass, n: int) -> None:
    """Refuse inertias no shaft joins to the motor: exactly one rigid-body mode."""
    reached = {0}
    frontier = [0]
    while frontier:
        node = frontier.pop()
        for s in mm.springs:
            for here, there in ((s.a, s.b), (s.b, s.a)):
                if here == node and there not in reached:
                    reached.add(there)
                    frontier.append(there)
    if len(reached) != n:
        loose = sorted(set(range(n)) - reached)
        raise InputError(
            f"multimass.springs: inertias {loose} are not connected to the motor (inertia 0); "
            "add the shafts that join them"
        )


def _validate_per_inertia(mm: MultiMass, n: int) -> None:
    """Refuse gear ratios and load shares that are not one real value per inertia."""
    if len(mm.gear_ratios) != n:
        raise InputError(
            f"multimass.gear_ratios: expected one gear ratio per inertia ({n}), "
            f"got {len(mm.gear_ratios)}"
        )
    for i, gr in enumerate(mm.gear_ratios):
        _finite_positive(gr, f"multimass.gear_ratios[{i}]")
    if len(mm.load_split) != n:
        raise InputError(
            f"multimass.load_split: expected one share per inertia ({n}), got {len(mm.load_split)}"
        )
    for i, share in enumerate(mm.load_split):
        if not (math.isfinite(share) and share >= 0.0):
            raise InputError(f"multimass.load_split[{i}]: expected a share >= 0, got {share!r}")
    if abs(sum(mm.load_split) - 1.0) > 1e-9:
        raise InputError(
            f"multimass.load_split: the shares must sum to 1, they sum to {sum(mm.load_split)!r}"
        )


def validate(mm: MultiMass) -> None:
    """Refuse a multi-mass description that cannot be a connected drivetrain."""
    n = len(mm.inertias)
    if n < 2:
        raise InputError(f"multimass.inertias: need at least 2 inertias, got {n}")
    for i, j in enumerate(mm.inertias):
        _finite_positive(j, f"multimass.inertias[{i}]")
    _validate_springs(mm, n)
    _check_connected(mm, n)
    _validate_per_inertia(mm, n)
    if not (isinstance(mm.sensor_spring, int) and 0 <= mm.sensor_spring < len(mm.springs)):
        raise InputError(
            f"multimass.sensor_spring: expected a spring index 0..{len(mm.springs) - 1}, "
            f"got {mm.sensor_spring!r}"
        )
    if mm.names and len(mm.names) != n:
        raise InputError(
            f"multimass.names: expected one name per inertia ({n}), got {len(mm.names)}"
        )
    if not (isinstance(mm.mode, int) and mm.mode >= 1):
        raise InputError(f"multimass.mode: expected a mode number >= 1, got {mm.mode!r}")


def inertia_names(mm: MultiMass) -> tuple[str, ...]:
    """Names of the inertias: as configured, else the thesis' J1..Jn (J1 the motor)."""
    return tuple(mm.names) if mm.names else tuple(f"J{i + 1}" for i in range(len(mm.inertias)))


def spring_names(mm: MultiMass) -> tuple[str, ...]:
    """Names of the shafts: as configured, else K<a><b> from 1-based inertia numbers (K12)."""
    sep = "" if len(mm.inertias) <= 9 else "_"
    return tuple(s.name if s.name else f"K{s.a + 1}{sep}{s.b + 1}" for s in mm.springs)


def incidence_matrix(mm: MultiMass) -> NDArray[np.float64]:
    """D (springs x inertias): shaft twist = D theta, from inertia a (+1) to b (-1)."""
    d = np.zeros((len(mm.springs), len(mm.inertias)))
    for k, s in enumerate(mm.springs):
        d[k, s.a] = 1.0
        d[k, s.b] = -1.0
    return d


def inertia_matrix(mm: MultiMass) -> NDArray[np.float64]:
    """J = diag(J_i) (s), per unit on the motor side."""
    validate(mm)
    return np.diag(np.asarray(mm.inertias, dtype=float))


def stiffness_matrix(mm: MultiMass) -> NDArray[np.float64]:
    """K = D' diag(k) D: each diagonal entry is the sum of the springs at that inertia (1/s)."""
    validate(mm)
    d = incidence_matrix(mm)
    k: NDArray[np.float64] = d.T @ np.diag([s.stiffness for s in mm.springs]) @ d
    return k


def damping_matrix(mm: MultiMass) -> NDArray[np.float64]:
    """C = D' diag(L) D, assembled like the spring matrix (pu torque per rad/s)."""
    validate(mm)
    d = incidence_matrix(mm)
    c: NDArray[np.float64] = d.T @ np.diag([s.damping for s in mm.springs]) @ d
    return c


@dataclass(frozen=True)
class ModalAnalysis:
    """Undamped modes of a multi-mass drivetrain, rigid-body mode 0 first.

    ``shapes[i]`` is mode i per inertia, scaled so its largest amplitude is 1
    and the motor's amplitude is >= 0; ``twists[i]`` the resulting twist per
    shaft (a minus b) and ``shaft_torques[i]`` that twist times the shaft's
    stiffness. ``motor_share[i]`` is the share of the mode's kinetic energy in
    the motor, ``damping_ratios[i]`` the modal damping ratio
    ``v' C v / (2 w v' J v)`` (0 for the rigid-body mode) and ``visible[i]``
    whether the motor sees the mode (see the module's rule).
    """

    frequencies_rad_s: tuple[float, ...]
    shapes: tuple[tuple[float, ...], ...]
    twists: tuple[tuple[float, ...], ...]
    shaft_torques: tuple[tuple[float, ...], ...]
    motor_share: tuple[float, ...]
    damping_ratios: tuple[float, ...]
    visible: tuple[bool, ...]

    @property
    def frequencies_hz(self) -> tuple[float, ...]:
        """Natural frequencies in Hz."""
        return tuple(w / (2.0 * math.pi) for w in self.frequencies_rad_s)

    @property
    def visible_modes(self) -> tuple[int, ...]:
        """Indices of the non-rigid modes visible at the motor, in frequency order."""
        return tuple(i for i in range(1, len(self.visible)) if self.visible[i])


def _eigen(mm: MultiMass) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Generalised symmetric eigenproblem K v = w^2 J v: (w^2 ascending, J-normalised v)."""
    lam, vecs = scipy.linalg.eigh(stiffness_matrix(mm), inertia_matrix(mm))
    scale = max(abs(lam[-1]), 1.0)
    lam = np.where(np.abs(lam) < 1e-12 * scale, 0.0, lam)
    if lam[0] < 0.0 or lam[1] <= 0.0:  # pragma: no cover - excluded by validate()
        raise InputError("multimass: the spring matrix is not positive semi-definite")
    lam[0] = 0.0
    return lam, vecs


def natural_frequencies(mm: MultiMass) -> NDArray[np.float64]:
    """Undamped natural frequencies (rad/s), ascending, rigid-body 0 first."""
    lam, _ = _eigen(mm)
    w: NDArray[np.float64] = np.sqrt(lam)
    return w


def modal_analysis(mm: MultiMass) -> ModalAnalysis:
    """Frequencies, normalised mode shapes, shaft twists, motor share and modal damping."""
    lam, vecs = _eigen(mm)
    w = np.sqrt(lam)
    jmat = inertia_matrix(mm)
    cmat = damping_matrix(mm)
    d = incidence_matrix(mm)
    k = np.array([s.stiffness for s in mm.springs])
    share = jmat[0, 0] * vecs[0, :] ** 2  # eigh normalises v' J v = 1
    # degenerate modes: the basis inside a repeated eigenvalue is arbitrary, so judge the group
    visible = np.zeros(len(w), dtype=bool)
    start = 0
    while start < len(w):
        stop = start + 1
        while stop < len(w) and w[stop] - w[start] <= _SAME_FREQUENCY * max(w[stop], 1.0):
            stop += 1
        visible[start:stop] = share[start:stop].sum() >= MOTOR_VISIBILITY
        start = stop
    shapes, twists, torques, zetas = [], [], [], []
    for i in range(len(w)):
        v = vecs[:, i]
        big = int(np.argmax(np.abs(v)))
        ref = v[0] if abs(v[0]) > 1e-9 * abs(v[big]) else v[big]
        shape = v / abs(v[big]) * (1.0 if ref >= 0.0 else -1.0)
        twist = d @ shape
        shapes.append(tuple(float(x) for x in shape))
        twists.append(tuple(float(x) for x in twist))
        torques.append(tuple(float(x) for x in k * twist))
        zetas.append(0.0 if w[i] == 0.0 else float(v @ cmat @ v / (2.0 * w[i])))
    return ModalAnalysis(
        frequencies_rad_s=tuple(float(x) for x in w),
        shapes=tuple(shapes),
        twists=tuple(twists),
        shaft_torques=tuple(torques),
        motor_share=tuple(float(x) for x in share),
        damping_ratios=tuple(zetas),
        visible=tuple(bool(x) for x in visible),
    )


def mode_shapes(mm: MultiMass) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Mode shapes (modes x inertias, max amplitude 1) and modal twists (modes x shafts)."""
    modes = modal_analysis(mm)
    return np.array(modes.shapes), np.array(modes.twists)


def motor_speed_zeros(mm: MultiMass) -> NDArray[np.float64]:
    """Anti-resonances (rad/s) of applied torque -> motor speed, ascending.

    They are the natural frequencies of the drivetrain with the motor locked;
    a locked mode whose shape does not load the motor (``K[0, 1:] u = 0`` to
    1e-9 relative) is left out, because an invisible mode of the free system
    cancels it exactly.
    """
    kmat = stiffness_matrix(mm)
    jmat = inertia_matrix(mm)
    lam, vecs = scipy.linalg.eigh(kmat[1:, 1:], jmat[1:, 1:])
    coupling = (kmat[0, 1:] @ vecs) ** 2  # u' J u = 1
    keep = coupling >= _EXACT_CANCELLATION * kmat[0, 0] * lam
    zeros: NDArray[np.float64] = np.sqrt(lam[keep])
    return zeros


def state_space(mm: MultiMass) -> control.StateSpace:
    """Named state-space model of the drivetrain (per unit).

    States: the twist of every shaft, then every inertia speed. Inputs:
    ``applied_torque`` (at the motor) and ``load_torque`` (taken at the
    inertias by ``load_split``). Outputs: ``tau_<shaft>`` for every shaft
    (``K twist + L (w_a - w_b)``), ``motor_speed``, then ``w_<inertia>``
    for every inertia. Speeds are per unit on each inertia's own base, so a
    roll's output is its per-unit roll speed (rad/s: times ``w_b / GR``).
    For a tree the model is minimal (one rigid-body pole at 0).
    """
    validate(mm)
    d = incidence_matrix(mm)
    m, n = d.shape
    jinv = np.diag(1.0 / np.asarray(mm.inertias, dtype=float))
    kd = np.diag([s.stiffness for s in mm.springs])
    ld = np.diag([s.damping for s in mm.springs])
    a = np.block([[np.zeros((m, m)), d], [-jinv @ d.T @ kd, -jinv @ d.T @ ld @ d]])
    b_applied = np.zeros(n)
    b_applied[0] = 1.0
    b = np.zeros((m + n, 2))
    b[m:, 0] = jinv @ b_applied
    b[m:, 1] = -jinv @ np.asarray(mm.load_split, dtype=float)
    c_torque = np.hstack([kd, ld @ d])
    c_speed = np.hstack([np.zeros((n, m)), np.eye(n)])
    c = np.vstack([c_torque, c_speed[:1], c_speed])
    shafts = spring_names(mm)
    masses = inertia_names(mm)
    return control.ss(
        a,
        b,
        c,
        np.zeros((c.shape[0], 2)),
        inputs=["applied_torque", "load_torque"],
        outputs=[f"tau_{s}" for s in shafts] + ["motor_speed"] + [f"w_{j}" for j in masses],
        states=[f"twist_{s}" for s in shafts] + [f"w_{j}" for j in masses],
        name="multimass",
    )


def frequency_responses(
    mm: MultiMass, w: ArrayLike, source: str = "applied_torque"
) -> dict[str, NDArray[np.complex128]]:
    """Complex responses from ``source`` to every output of :func:`state_space` at w (rad/s).

    Evaluated as ``C (jw I - A)^-1 B`` by a linear solve per frequency (no
    polynomials); keys are the output names.
    """
    sys = state_space(mm)
    if source not in sys.input_labels:
        raise InputError(f"source: expected one of {sys.input_labels}, got {source!r}")
    col = sys.input_labels.index(source)
    a, b, c = np.asarray(sys.A), np.asarray(sys.B)[:, col], np.asarray(sys.C)
    eye = np.eye(a.shape[0])
    grid = np.atleast_1d(np.asarray(w, dtype=float))
    h = np.empty((c.shape[0], grid.size), dtype=complex)
    for i, wi in enumerate(grid):
        h[:, i] = c @ np.linalg.solve(1j * wi * eye - a, b)
    return {name: h[k] for k, name in enumerate(sys.output_labels)}


def _mode_groups(mm: MultiMass) -> tuple[ModalAnalysis, list[list[int]]]:
    """Modal analysis plus the modes grouped by (numerically) equal frequency."""
    modes = modal_analysis(mm)
    w = modes.frequencies_rad_s
    groups: list[list[int]] = []
    for i in range(len(w)):
        if groups and w[i] - w[groups[-1][0]] <= _SAME_FREQUENCY * max(w[i], 1.0):
            groups[-1].append(i)
        else:
            groups.append([i])
    return modes, groups


def selected_mode(mm: MultiMass, mode: int | None = None) -> tuple[int, float, float, float]:
    """The mode the equivalent model matches: (index, w0 rad/s, wz rad/s, modal damping ratio).

    ``mode`` (default ``mm.mode``) counts only modes visible at the motor;
    wz is the motor-speed anti-resonance between the previous visible mode
    (or 0) and w0, from the receptance without the invisible modes in that
    interval (module rule).
    """
    mode = mm.mode if mode is None else mode
    modes, groups = _mode_groups(mm)
    _, vecs = _eigen(mm)
    w = modes.frequencies_rad_s
    # (w^2, residue of the motor receptance, first index) per distinct frequency
    terms = [(w[g[0]] ** 2, float(sum(vecs[0, i] ** 2 for i in g)), g[0]) for g in groups]
    poles = [t for t in terms if t[2] == 0 or modes.visible[t[2]]]
    if not (isinstance(mode, int) and 1 <= mode <= len(poles) - 1):
        raise InputError(
            f"multimass.mode: expected 1..{len(poles) - 1} (modes visible at the motor), "
            f"got {mode!r}"
        )
    lower, _, _ = poles[mode - 1]
    upper, _, index = poles[mode]

    def cleared(x: float) -> float:
        """Receptance times (upper - x)(x - lower): finite, < 0 at lower, > 0 at upper.

        Modes strictly between lower and upper are the invisible ones: left out.
        """
        total = 0.0
        for x_i, r_i, _ in terms:
            if x_i == lower:
                total -= r_i * (upper - x)
            elif x_i == upper:
                total += r_i * (x - lower)
            elif not lower < x_i < upper:
                total += r_i * (upper - x) * (x - lower) / (x_i - x)
        return total

    x_zero = scipy.optimize.brentq(cleared, lower, upper, xtol=1e-15 * upper, rtol=1e-15)
    return index, w[index], math.sqrt(x_zero), modes.damping_ratios[index]


def equivalent_two_inertia(mm: MultiMass, mode: int | None = None) -> TwoInertia:
    """Two-inertia model of one mode: same total inertia, same w0 and motor-speed wz.

    J1 = JT (wz/w0)^2 and J2 = JT - J1 put the anti-resonance sqrt(K/J2) at wz
    once K = wz^2 J2 puts the resonance at w0; the damping L gives the mode's
    modal damping ratio.
    """
    _, w0, wz, zeta = selected_mode(mm, mode)
    return TwoInertia.from_statistics(w0, wz, float(sum(mm.inertias)), zeta)
