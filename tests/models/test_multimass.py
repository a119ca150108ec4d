"""Multi-mass drivetrains against independent computations (hand-built matrices, eigh, det)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

from recgen.core.drive import MultiMass, Spring, TwoInertia
from recgen.core.errors import InputError
from recgen.models import multimass as mmod

# --- a 4-inertia chain with a gearbox (thesis fig. 10-1), physical units ----------------------
# J1 motor, J2 motor-side gear, J3 load-side gear, J4 rolls; GR = motor speed / roll speed.
GR = 0.58
J_PHYS = (4000.0, 300.0, 150.0, 2500.0)  # kg m^2
K_PHYS = (9.0e7, 4.0e7, 1.2e7)  # N m / rad: K12 (motor side), K23, K34 (load side)
T_B, W_B = 2.0e5, 26.0  # torque base N m, speed base rad/s


def _chain_pu() -> MultiMass:
    """The chain reflected to the motor and made per unit, with mmod.reflect."""
    pu = W_B / T_B
    j = (
        J_PHYS[0] * pu,
        J_PHYS[1] * pu,
        mmod.reflect(J_PHYS[2], GR) * pu,
        mmod.reflect(J_PHYS[3], GR) * pu,
    )
    k12 = K_PHYS[0] * pu
    k23 = mmod.reflect(K_PHYS[1], GR) * pu
    k34 = mmod.reflect(K_PHYS[2], GR) * pu
    springs = (Spring(0, 1, k12), Spring(1, 2, k23), Spring(2, 3, k34))
    return MultiMass(j, springs, (1.0, 1.0, GR, GR), (0.0, 0.0, 0.0, 1.0))


def _chain_physical_frequencies() -> np.ndarray:
    """Natural frequencies from the geared equations in physical coordinates (no reflection).

    Angles: theta1, theta2 on the motor side, theta3, theta4 on the load side;
    the gear turns theta2 into theta2 / GR at the K23 shaft. Potential energy
    1/2 sum k (twist)^2 with twists theta1-theta2, theta2/GR-theta3, theta3-theta4.
    """
    t = np.array([[1.0, -1.0, 0.0, 0.0], [0.0, 1.0 / GR, -1.0, 0.0], [0.0, 0.0, 1.0, -1.0]])
    k = t.T @ np.diag(K_PHYS) @ t
    lam = scipy.linalg.eigh(k, np.diag(J_PHYS), eigvals_only=True)
    return np.sqrt(np.clip(lam, 0.0, None))


# --- a tree: motor, pinion stand feeding two spindles and two roll sets ----------------------
# 0 motor, 1 pinion stand, 2 upper spindle, 3 upper rolls, 4 lower spindle, 5 lower rolls.
TJ = (0.30, 0.12, 0.02, 0.25, 0.02, 0.25)
TK = {"K12": 2500.0, "K23": 900.0, "K34": 1400.0, "K25": 900.0, "K56": 1400.0}


def _tree(upper_rolls: float = 0.25, damping: float = 0.0) -> MultiMass:
    j = TJ[:3] + (upper_rolls,) + TJ[4:]
    springs = (
        Spring(0, 1, TK["K12"], damping, "motor"),
        Spring(1, 2, TK["K23"], damping, "top_spindle"),
        Spring(2, 3, TK["K34"], damping, "top_coupling"),
        Spring(1, 4, TK["K25"], damping, "bottom_spindle"),
        Spring(4, 5, TK["K56"], damping, "bottom_coupling"),
    )
    return MultiMass(j, springs, (1.0,) + (0.58,) * 5, (0, 0, 0, 0.5, 0, 0.5))


def _tree_matrices_by_hand(upper_rolls: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """J and K of the tree written out entry by entry."""
    k12, k23, k34, k25, k56 = (TK[n] for n in ("K12", "K23", "K34", "K25", "K56"))
    # fmt: off
    k = np.array([
        [k12,  -k12,              0.0,        0.0,  0.0,        0.0],
        [-k12, k12 + k23 + k25,  -k23,        0.0,  -k25,       0.0],
        [0.0,  -k23,              k23 + k34, -k34,  0.0,        0.0],
        [0.0,  0.0,              -k34,        k34,  0.0,        0.0],
        [0.0,  -k25,              0.0,        0.0,  k25 + k56, -k56],
        [0.0,  0.0,               0.0,        0.0, -k56,        k56],
    ])
    # fmt: on
    j = np.diag([TJ[0], TJ[1], TJ[2], upper_rolls, TJ[4], TJ[5]])
    return j, k


def _det_sign_changes(j: np.ndarray, k: np.ndarray, w: np.ndarray) -> None:
    """Each non-zero w is a root of det(K - w^2 J): the sign flips across it (or it is double)."""
    for wi in w[w > 0]:
        lo = np.linalg.det(k - (wi * (1 - 1e-7)) ** 2 * j)
        hi = np.linalg.det(k - (wi * (1 + 1e-7)) ** 2 * j)
        mid = np.linalg.svd(k - wi**2 * j, compute_uv=False)
        assert mid[-1] / mid[0] < 1e-9
        assert lo * hi <= 0.0 or abs(lo) < 1e-6 * abs(np.linalg.det(k + wi**2 * j))


def test_chain_matrices_and_frequencies_match_the_geared_physical_model():
    mm = _chain_pu()
    k = mmod.stiffness_matrix(mm)
    # diagonal = sum of springs at each inertia (hand)
    s = [sp.stiffness for sp in mm.springs]
    assert np.allclose(np.diag(k), [s[0], s[0] + s[1], s[1] + s[2], s[2]], rtol=1e-15)
    assert np.allclose(k.sum(axis=1), 0.0, atol=1e-12 * k.max())
    w = mmod.natural_frequencies(mm)
    ref = _chain_physical_frequencies()  # per-unit scaling cancels in w^2 = K/J
    assert w[0] == 0.0
    assert np.allclose(w[1:], ref[1:], rtol=1e-10)
    _det_sign_changes(mmod.inertia_matrix(mm), k, w)


def test_reflect_is_one_over_gr_squared():
    assert mmod.reflect(1.0, 0.58) == pytest.approx(2.9726516052318668, rel=1e-15)
    with pytest.raises(InputError, match="gear_ratio"):
        mmod.reflect(1.0, 0.0)


def test_tree_matrices_and_eigen_against_hand_built_ones():
    mm = _tree()
    j, k = _tree_matrices_by_hand()
    assert np.array_equal(mmod.inertia_matrix(mm), j)
    assert np.allclose(mmod.stiffness_matrix(mm), k, rtol=0, atol=1e-12)
    ref = np.sqrt(np.clip(scipy.linalg.eigh(k, j, eigvals_only=True), 0, None))
    w = mmod.natural_frequencies(mm)
    assert np.allclose(w[1:], ref[1:], rtol=1e-12)
    assert w[0] == 0.0
    _det_sign_changes(j, k, w)
    # the poles of the state-space model are the same modes (+-jw, one rigid-body 0)
    poles = np.linalg.eigvals(mmod.state_space(mm).A)
    assert np.allclose(np.sort(np.abs(poles.imag))[1::2], np.sort(w)[1:], rtol=1e-8)


def test_symmetric_tree_hides_the_roll_sets_fighting_each_other_from_the_motor():
    mm = _tree()
    modes = mmod.modal_analysis(mm)
    # the antisymmetric modes are those of one branch clamped at the pinion (hand: 2x2 eigen)
    kb = np.array([[TK["K23"] + TK["K34"], -TK["K34"]], [-TK["K34"], TK["K34"]]])
    branch = np.sqrt(scipy.linalg.eigh(kb, np.diag([TJ[2], TJ[3]]), eigvals_only=True))
    hidden = [
        w for w, e in zip(modes.frequencies_rad_s, modes.motor_share, strict=True) if e < 1e-20
    ]
    assert np.allclose(sorted(hidden), branch, rtol=1e-10)
    assert not any(modes.visible[modes.frequencies_rad_s.index(w)] for w in hidden)
    # mode 1 of the equivalent model skips the hidden mode if it lies below
    index, w0, wz, _ = mmod.selected_mode(mm, 1)
    assert branch[0] < w0  # the hidden mode lies below the chosen one
    assert modes.visible[index]
    ref = np.sqrt(
        np.clip(scipy.linalg.eigh(*_tree_matrices_by_hand()[::-1], eigvals_only=True), 0, None)
    )
    assert w0 == pytest.approx(
        min(w for w in ref[1:] if not np.isclose(w, branch).any()), rel=1e-12
    )
    # the hidden frequencies are not anti-resonances of the motor speed
    zeros = mmod.motor_speed_zeros(mm)
    assert not np.any(np.isclose(zeros[:, None], branch[None, :], rtol=1e-8))
    # shaft twist of a hidden mode: the motor shaft stays still, the two spindles twist opposite
    hid = modes.frequencies_rad_s.index(hidden[0])
    tw = dict(zip(mmod.spring_names(mm), modes.twists[hid], strict=True))
    assert abs(tw["motor"]) < 1e-9
    assert tw["top_spindle"] == pytest.approx(-tw["bottom_spindle"], rel=1e-9)
    assert max(abs(x) for x in modes.shapes[hid]) == pytest.approx(1.0, rel=1e-15)


def _receptance(j: np.ndarray, k: np.ndarray, w: float) -> float:
    """[(K - w^2 J)^-1]_00: motor angle per applied torque (independent of the module)."""
    e0 = np.zeros(j.shape[0])
    e0[0] = 1.0
    return float(np.linalg.solve(k - w**2 * j, e0)[0])


def _receptance_zeros(j: np.ndarray, k: np.ndarray, top: float) -> list[float]:
    """Zeros of the motor receptance below ``top``: sign changes where |R| passes through 0."""
    grid = np.linspace(top * 1e-3, top * (1 - 1e-6), 4001)
    r = np.array([_receptance(j, k, x) for x in grid])
    scale = np.median(np.abs(r))
    zeros = []
    for i in np.nonzero(np.sign(r[:-1]) != np.sign(r[1:]))[0]:
        root = scipy.optimize.brentq(lambda x: _receptance(j, k, x), grid[i], grid[i + 1])
        if abs(_receptance(j, k, root)) < 1e-9 * scale:  # a zero, not a pole's jump
            zeros.append(root)
    return zeros


@pytest.mark.parametrize("system", ["chain", "tree", "tree_asym"])
def test_equivalent_two_inertia_matches_the_motor_speed_response_near_its_mode(system):
    mm = {"chain": _chain_pu(), "tree": _tree(), "tree_asym": _tree(upper_rolls=0.26)}[system]
    j, k = mmod.inertia_matrix(mm), mmod.stiffness_matrix(mm)
    lam, vecs = scipy.linalg.eigh(k, j)
    ref_w = np.sqrt(np.clip(lam, 0, None))
    share = j[0, 0] * vecs[0] ** 2
    eq = mmod.equivalent_two_inertia(mm)
    assert eq.total_inertia == pytest.approx(sum(mm.inertias), rel=1e-12)
    # resonance: the lowest full-system mode holding at least 0.1 % of its energy in the motor
    first = ref_w[1:][share[1:] >= 1e-3][0]
    assert eq.resonance == pytest.approx(first, rel=1e-6)
    zeros = _receptance_zeros(j, k, first)
    skipped = [w for w, e in zip(ref_w[1:], share[1:], strict=True) if w < first]
    if system == "tree_asym":
        # a slightly asymmetric roll set: a barely visible mode (0.04 % share) below w0 brings a
        # near pole-zero pair; the equivalent matches the dominant zero (the lowest), to 0.1 %
        assert len(skipped) == 1 and len(zeros) == 2
        assert eq.antiresonance == pytest.approx(zeros[0], rel=1e-3)
    else:
        assert eq.antiresonance == pytest.approx(zeros[-1], rel=1e-6)
    # magnitude between the anti-resonance and the resonance, 5 % away from both
    w = np.linspace(eq.antiresonance * 1.05, eq.resonance * 0.95, 200)
    for ws in skipped:  # not across a near-cancelling pair
        w = w[np.abs(w / ws - 1) > 0.03]
    full = np.abs(mmod.frequency_responses(mm, w)["motor_speed"])
    indep = np.abs([wi * _receptance(j, k, wi) for wi in w])
    assert np.allclose(full, indep, rtol=1e-8)  # the state-space model agrees with K, J
    s = 1j * w
    g2 = (eq.load_inertia * s**2 + eq.stiffness) / (
        s * (eq.motor_inertia * eq.load_inertia * s**2 + eq.stiffness * eq.total_inertia)
    )
    # measured: chain 0.35 %, symmetric tree 2.2 %, asymmetric tree 2.3 % (off the pair)
    assert np.max(np.abs(np.abs(g2) - full) / full) < 0.05


def test_two_masses_reduce_to_the_two_inertia_formulas():
    ti = TwoInertia(0.21, 0.087, 2500.0, 1.3)
    mm = MultiMass(
        (ti.motor_inertia, ti.load_inertia),
        (Spring(0, 1, ti.stiffness, ti.damping),),
        (1.0, 1.0),
        (0.0, 1.0),
    )
    modes = mmod.modal_analysis(mm)
    assert modes.frequencies_rad_s[1] == pytest.approx(ti.resonance, rel=1e-12)
    assert modes.damping_ratios[1] == pytest.approx(ti.damping_ratio, rel=1e-12)
    assert modes.motor_share[1] == pytest.approx(ti.ripple_gain, rel=1e-12)  # J1 a^2 = J2/JT
    eq = mmod.equivalent_two_inertia(mm)
    for name in ("motor_inertia", "load_inertia", "stiffness", "damping"):
        assert getattr(eq, name) == pytest.approx(getattr(ti, name), rel=1e-9), name
    # applied torque -> shaft torque and -> load speed, from the hand-written transfer functions
    w = np.array([10.0, 100.0, 0.9 * ti.resonance, 1.3 * ti.resonance, 500.0])
    s = 1j * w
    j1, j2, k, ell = ti.motor_inertia, ti.load_inertia, ti.stiffness, ti.damping
    den = j1 * j2 * s**2 + ell * (j1 + j2) * s + k * (j1 + j2)
    resp = mmod.frequency_responses(mm, w)
    assert np.allclose(resp["tau_K12"], j2 * (ell * s + k) / den, rtol=1e-10)
    assert np.allclose(resp["w_J2"], (ell * s + k) / (s * den), rtol=1e-10)
    assert np.allclose(resp["motor_speed"], (j2 * s**2 + ell * s + k) / (s * den), rtol=1e-10)
    # eq. 3.16 resonant gain at w0 (the brief's exact form)
    peak = abs(mmod.frequency_responses(mm, [ti.resonance])["tau_K12"][0])
    z = ti.damping_ratio
    assert peak == pytest.approx(ti.ripple_gain * math.sqrt(1 + 4 * z * z) / (2 * z), rel=1e-9)


def test_state_space_names_and_load_split():
    mm = _tree()
    sys = mmod.state_space(mm)
    assert sys.input_labels == ["applied_torque", "load_torque"]
    assert sys.output_labels[:5] == [
        "tau_motor",
        "tau_top_spindle",
        "tau_top_coupling",
        "tau_bottom_spindle",
        "tau_bottom_coupling",
    ]
    assert sys.output_labels[5:7] == ["motor_speed", "w_J1"]
    assert sys.nstates == 11  # 5 twists + 6 speeds: minimal for a tree
    # a steady load torque: each roll set takes half, so each spindle carries 1/2 of it (DC)
    resp = mmod.frequency_responses(mm, [1e-4], source="load_torque")
    # at DC the rigid body accelerates; shaft torques tend to the static split of 1 pu load
    # minus the inertial share: tau = share_downstream - J_downstream / JT (hand)
    jt = sum(mm.inertias)
    assert resp["tau_top_spindle"][0].real == pytest.approx(0.5 - (TJ[2] + TJ[3]) / jt, rel=1e-6)
    assert resp["tau_motor"][0].real == pytest.approx(1.0 - (jt - TJ[0]) / jt, rel=1e-6)


def test_modal_damping_of_uniformly_damped_tree_is_positive_and_small():
    mm = _tree(damping=0.5)
    modes = mmod.modal_analysis(mm)
    v = scipy.linalg.eigh(mmod.stiffness_matrix(mm), mmod.inertia_matrix(mm))[1]
    c = mmod.damping_matrix(mm)
    for i in range(1, len(mm.inertias)):
        w = modes.frequencies_rad_s[i]
        assert modes.damping_ratios[i] == pytest.approx(v[:, i] @ c @ v[:, i] / (2 * w), rel=1e-9)
    eq = mmod.equivalent_two_inertia(mm)
    i = mmod.selected_mode(mm)[0]
    assert eq.damping_ratio == pytest.approx(modes.damping_ratios[i], rel=1e-9)


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"inertias": (0.3, -0.1)}, r"multimass.inertias\[1\]"),
        ({"springs": (Spring(0, 2, 10.0),)}, r"multimass.springs\[0\].b"),
        ({"springs": (Spring(0, 1, 0.0),)}, r"multimass.springs\[0\].stiffness"),
        ({"load_split": (0.5, 0.4)}, "multimass.load_split"),
        ({"gear_ratios": (1.0,)}, "multimass.gear_ratios"),
        ({"sensor_spring": 3}, "multimass.sensor_spring"),
        ({"mode": 2}, "multimass.mode"),
    ],
)
def test_bad_multimass_is_refused_naming_the_field(change, field):
    base = {
        "inertias": (0.3, 0.1),
        "springs": (Spring(0, 1, 10.0),),
        "gear_ratios": (1.0, 1.0),
        "load_split": (0.0, 1.0),
    }
    base.update(change)
    mm = MultiMass(**base)
    with pytest.raises(InputError, match=field):
        mmod.equivalent_two_inertia(mm)


def test_disconnected_inertia_is_refused():
    mm = MultiMass((0.3, 0.1, 0.2), (Spring(0, 1, 10.0),), (1, 1, 1), (0, 0.5, 0.5))
    with pytest.raises(InputError, match=r"not connected to the motor"):
        mmod.natural_frequencies(mm)
