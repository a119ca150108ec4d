"""Drive files: the bundled examples, unit systems, mechanics forms, sections, multi-mass."""

import math
import typing
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from recgen.commands.common import load_drive
from recgen.config import NotchSection, load_config, parse_config
from recgen.core.drive import NOTCH_PRESETS, PRESET_FREQUENCY_FACTOR
from recgen.core.errors import InputError
from recgen.core.names import check_c_identifier
from recgen.io.resources import example_config

DATA = Path(__file__).resolve().parents[1] / "data"
LB_KG, G, IN_M, FT_M = 0.45359237, 9.80665, 0.0254, 0.3048
LBF_IN = LB_KG * G * IN_M  # N m per lbf in (exact)
LBF_FT = LB_KG * G * FT_M
LB_FT2 = LB_KG * FT_M**2  # kg m^2 per lb ft^2 (exact)

REGULATORS = """
[torque_regulator]
bandwidth = "200 rad/s"
delay = "8 ms"
pade_order = 2

[speed_regulator]
type = "conventional"
inner = "20 rad/s"
outer = "10 rad/s"
"""


def lab_text(mechanics: str, drive: str | None = None, extra: str = "") -> str:
    """A lab-like drive file with the given [mechanics] body."""
    drive = drive or 'torque_base = "6593 lbf*in"\nspeed_base = "150 rpm"\n'
    return f'[drive]\nname = "lab"\n{drive}\n[mechanics]\n{mechanics}\n{REGULATORS}\n{extra}'


def rel(a: float, b: float) -> float:
    """Relative difference."""
    return abs(a - b) / abs(b)


# --------------------------------------------------------------------------- examples


def test_lab_example_matches_tables_5_1_and_5_2():
    """J_pu 0.297 s, w0 292 rad/s, wz 245 rad/s, J2/JT 0.296, from the raw table values."""
    drive = load_config(example_config("lab_15hp"))
    m = drive.mechanics
    wb = 150 * 2 * math.pi / 60
    tb = 6593 * LBF_IN
    j1, j2 = 87.7 * LBF_IN, 36.9 * LBF_IN  # in-lbf-s^2 -> kg m^2
    k, l = 2215800 * LBF_IN, 15 * LBF_IN
    jpu = wb * (j1 + j2) / tb
    assert jpu == pytest.approx(0.297, abs=5e-4)  # table 5-2
    assert m.total_inertia == pytest.approx(jpu, rel=1e-12)
    assert m.motor_inertia == pytest.approx(wb * j1 / tb, rel=1e-12)
    assert m.stiffness == pytest.approx(wb * k / tb, rel=1e-12)
    assert m.damping == pytest.approx(wb * l / tb, rel=1e-12)
    # resonance and anti-resonance do not depend on the bases: compute in lbf-in units
    w0 = math.sqrt(2215800 * (87.7 + 36.9) / (87.7 * 36.9))
    wz = math.sqrt(2215800 / 36.9)
    assert w0 == pytest.approx(292, abs=0.5) and wz == pytest.approx(245, abs=0.5)
    assert m.resonance == pytest.approx(w0, rel=1e-12)
    assert m.antiresonance == pytest.approx(wz, rel=1e-12)
    assert m.ripple_gain == pytest.approx(36.9 / 124.6, rel=1e-12)
    assert m.ripple_gain == pytest.approx(0.296, abs=5e-4)
    assert drive.name == "lab_15hp" and drive.pole_pairs == 2
    assert drive.torque_base == pytest.approx(745, abs=0.5)  # domain brief: 745 N m
    tr, sr, rec, notch = drive.torque_regulator, drive.speed_regulator, drive.rec, drive.notch
    # thesis 5.4: the 7.4 ms budget outside the compensator, designed for 8 ms (issue 20)
    assert (tr.bandwidth, tr.delay, tr.pade_order) == (200.0, pytest.approx(0.0074), 2)
    assert (rec.computation_delay, rec.design_delay) == (0.0, pytest.approx(0.008))
    assert (sr.kind, sr.inner, sr.outer) == ("conventional", 20.0, 10.0)
    assert (rec.dynamics, rec.target_damping, rec.ltr_q, rec.output_gain) == (
        "estimator",
        0.25,
        100.0,
        0.55,
    )
    assert rec.sample_time == pytest.approx(1e-3, rel=1e-15)
    assert (notch.frequency, notch.numerator_damping, notch.denominator_damping) == (
        285.0,
        0.0,
        0.2,
    )


def test_mill_example_matches_table_11_2():
    """w0 114, wz 69 rad/s, J_pu 0.71 s, J2/J1 1.74, J2/JT 0.63 (table 11-2)."""
    drive = load_config(example_config("mill_stand"))
    m = drive.mechanics
    assert m.resonance == pytest.approx(114.0, rel=1e-12)
    assert m.antiresonance == pytest.approx(69.0, rel=1e-12)
    assert m.total_inertia == pytest.approx(0.71, rel=1e-12)
    # wz/w0 = sqrt(J1/JT) -> J1 = JT (69/114)^2
    j1 = 0.71 * (69 / 114) ** 2
    assert m.motor_inertia == pytest.approx(j1, rel=1e-12)
    # J2/J1 = (w0/wz)^2 - 1 = 1.730; the thesis prints 1.74 from unrounded w0 and wz
    assert m.load_inertia / m.motor_inertia == pytest.approx((114 / 69) ** 2 - 1, rel=1e-12)
    assert m.load_inertia / m.motor_inertia == pytest.approx(1.74, abs=0.015)
    assert m.ripple_gain == pytest.approx(0.63, abs=0.005)
    assert m.damping == 0.0
    assert drive.speed_base == pytest.approx(250 * 2 * math.pi / 60, rel=1e-15)
    assert drive.torque_base is None
    assert drive.torque_regulator.pade_order == 1
    assert drive.rec.dc_block == 100.0 and drive.rec.ltr_q == 30.0
    assert drive.rec.target_damping == 0.3
    assert (drive.notch.frequency, drive.notch.numerator_damping) == (110.0, 0.1)


def test_load_drive_defaults_to_the_lab_example():
    """``load_drive(None)`` is the bundled lab drive, the main job's default."""
    assert load_drive(None) == load_config(example_config("lab_15hp"))
    assert load_drive(example_config("mill_stand")).name == "mill_stand"


def test_source_keeps_the_text_as_written():
    """Drive.source keeps the original strings for the coefficient sheet."""
    drive = load_config(example_config("lab_15hp"))
    assert drive.source["mechanics.stiffness"] == "2215800 lbf*in/rad"
    assert drive.source["drive.speed_base"] == "150 rpm"
    assert drive.source["torque_regulator.pade_order"] == "2"
    assert drive.config_path.endswith("lab_15hp.toml")


# --------------------------------------------------------------------------- unit systems


def test_same_drive_in_three_unit_systems():
    """in-lbf-s^2, kg m^2 / N m and WK^2 lb ft^2 give the same per-unit model to 1e-9."""
    english = lab_text(
        'motor_inertia = "87.7 lbf*in*s^2"\nload_inertia = "36.9 lbf*in*s^2"\n'
        'stiffness = "2215800 lbf*in/rad"\ndamping = "15 lbf*in*s/rad"\n'
    )
    si = lab_text(
        f'motor_inertia = "{87.7 * LBF_IN!r} kg*m^2"\nload_inertia = "{36.9 * LBF_IN!r} kg*m^2"\n'
        f'stiffness = "{2215800 * LBF_IN!r} N*m/rad"\ndamping = "{15 * LBF_IN!r} N*m*s/rad"\n',
        drive=f'torque_base = "{6593 * LBF_IN!r} N*m"\nspeed_base = "{5 * math.pi!r} rad/s"\n',
    )
    wk2 = lab_text(
        f'motor_inertia = "{87.7 * LBF_IN / LB_FT2!r} lb*ft^2"\n'
        f'load_inertia = "{36.9 * LBF_IN / LB_FT2!r} lb*ft^2"\n'
        f'stiffness = "{2215800 / 12!r} lbf*ft/rad"\ndamping = "{15 / 12!r} lbf*ft*s/rad"\n',
        drive=f'torque_base = "{6593 / 12!r} lbf*ft"\nspeed_base = "2.5 Hz"\n',
    )
    models = [parse_config(text, name).mechanics for name, text in
              (("english", english), ("si", si), ("wk2", wk2))]  # fmt: skip
    ref = models[0]
    for other in models[1:]:
        for field in ("motor_inertia", "load_inertia", "stiffness", "damping"):
            assert rel(getattr(other, field), getattr(ref, field)) < 1e-9, field


def test_hz_and_rad_s_mean_the_same_resonance():
    """ "46.49 Hz" and "292.1 rad/s" give the same statistics model (to the digits given)."""
    text = 'resonance = "{}"\nantiresonance = "245 rad/s"\ninertia = 0.297\n'
    hz = parse_config(lab_text(text.format("46.49 Hz")), "hz.toml").mechanics
    rad = parse_config(lab_text(text.format("292.1 rad/s")), "rad.toml").mechanics
    assert hz.resonance == pytest.approx(2 * math.pi * 46.49, rel=1e-12)
    assert hz.resonance == pytest.approx(rad.resonance, rel=1e-4)
    assert hz.stiffness == pytest.approx(rad.stiffness, rel=3e-4)
    # "18 Hz" is 113.097 rad/s, not 18
    mill = parse_config(lab_text(text.format("18 Hz").replace("245", "69")), "m").mechanics
    assert mill.resonance == pytest.approx(113.097, abs=5e-4)


# --------------------------------------------------------------------------- forms


def test_per_unit_form_equals_physical():
    """Per-unit values written directly give the same model as the physical form."""
    lab = load_config(example_config("lab_15hp")).mechanics
    text = (
        f"motor_inertia_pu = {lab.motor_inertia!r}\nload_inertia_pu = {lab.load_inertia!r}\n"
        f"stiffness_pu = {lab.stiffness!r}\ndamping_pu = {lab.damping!r}\n"
    )
    pu = parse_config(lab_text(text, drive=" "), "pu.toml")
    assert pu.mechanics == lab
    assert pu.torque_base is None and pu.speed_base is None
    seconds = parse_config(
        lab_text('motor_inertia_pu = "209 ms"\nload_inertia_pu = 0.088\nstiffness_pu = 5279\n'),
        "s.toml",
    )
    assert seconds.mechanics.motor_inertia == pytest.approx(0.209, rel=1e-15)


def test_damping_ratio_forms():
    """zeta = L / (2 sqrt(K Je)): given as a ratio, L follows; statistics keep zeta."""
    zeta = 0.02
    stats = parse_config(
        lab_text(f'resonance = "114 rad/s"\nantiresonance = "69 rad/s"\ninertia = 0.71\n'
                 f"damping_ratio = {zeta}\n"),
        "s.toml",
    ).mechanics  # fmt: skip
    j1 = 0.71 * (69 / 114) ** 2
    j2 = 0.71 - j1
    k = 69**2 * j2
    assert stats.damping == pytest.approx(2 * zeta * math.sqrt(k * j1 * j2 / 0.71), rel=1e-12)
    assert stats.damping_ratio == pytest.approx(zeta, rel=1e-12)
    phys = parse_config(
        lab_text('motor_inertia = "87.7 lbf*in*s^2"\nload_inertia = "36.9 lbf*in*s^2"\n'
                 'stiffness = "2215800 lbf*in/rad"\ndamping_ratio = 0.01\n'),
        "p.toml",
    ).mechanics  # fmt: skip
    assert phys.damping_ratio == pytest.approx(0.01, rel=1e-12)


def test_notch_presets_and_default():
    """Presets fix (zn, z0); a preset notch sits at 0.975 w0 unless frequency is given."""
    base = lab_text('resonance = "292 rad/s"\nantiresonance = "245 rad/s"\ninertia = 0.297\n')
    hard = parse_config(base + '[notch]\npreset = "hard"\n', "h").notch
    assert (hard.numerator_damping, hard.denominator_damping) == (0.0, 0.2)
    assert hard.frequency == pytest.approx(0.975 * 292, rel=1e-12)
    assert hard.frequency == pytest.approx(285, abs=0.5)  # the thesis' lab notch
    soft = parse_config(base + '[notch]\npreset = "soft"\nfrequency = "100 rad/s"\n', "s").notch
    assert (soft.numerator_damping, soft.denominator_damping, soft.frequency) == (
        0.15,
        0.45,
        100.0,
    )
    assert NOTCH_PRESETS["soft"] == (0.15, 0.45) and PRESET_FREQUENCY_FACTOR == 0.975
    # the schema accepts exactly the presets recgen.core.drive defines (one list of names)
    accepted = typing.get_args(NotchSection.model_fields["preset"].annotation)
    assert set(typing.get_args(accepted[0])) == set(NOTCH_PRESETS) and accepted[1] is type(None)
    default = parse_config(base, "d").notch  # no [notch]: a hard preset
    assert default.preset == "hard" and default.frequency == hard.frequency
    lag = parse_config(base + '[notch]\nkind = "lag"\nlag_frequency = "10 Hz"\n', "l").notch
    assert lag.kind == "lag" and lag.lag_frequency == pytest.approx(20 * math.pi, rel=1e-15)


def test_rec_section_options():
    """ltr_q "auto" -> None, derate_inner, dc_block in Hz, defaults from RecSpec."""
    base = lab_text('resonance = "292 rad/s"\nantiresonance = "245 rad/s"\ninertia = 0.297\n')
    rec = parse_config(
        base + '[rec]\nltr_q = "auto"\nderate_inner = "auto"\ndc_block = "10 Hz"\n'
        'dynamics = "compensator"\nprewarp = "none"\nsensor_bandwidth = "2000 rad/s"\n',
        "r",
    ).rec
    assert rec.ltr_q is None and rec.derate_inner == "auto" and rec.dynamics == "compensator"
    assert rec.dc_block == pytest.approx(20 * math.pi, rel=1e-15)
    assert (rec.output_clamp, rec.input_full_scale, rec.sample_time) == (0.67, 2.0, 1e-3)
    assert parse_config(base + "[rec]\nderate_inner = 0.63\n", "r").rec.derate_inner == 0.63


def test_work_torque_regulator():
    """work_torque: inner = 2 wc, outer = wc / 2 (domain brief), feedforward kept."""
    text = lab_text(
        'resonance = "292 rad/s"\nantiresonance = "245 rad/s"\ninertia = 0.297\n'
    ).replace(
        'type = "conventional"\ninner = "20 rad/s"\nouter = "10 rad/s"',
        'type = "work_torque"\nclosed_loop = "10 rad/s"\nfeedforward = "40 rad/s"\n'
        'other_rates = [["10 rad/s", "5 rad/s"], ["3 Hz", "1 Hz"]]',
    )
    sr = parse_config(text, "w").speed_regulator
    assert (sr.kind, sr.closed_loop, sr.feedforward, sr.inner, sr.outer) == (
        "work_torque",
        10.0,
        40.0,
        20.0,
        5.0,
    )
    assert sr.other_rates[0] == (10.0, 5.0)
    assert sr.other_rates[1] == pytest.approx((6 * math.pi, 2 * math.pi), rel=1e-15)


@pytest.mark.parametrize("name", ["lab_15hp", "_x", "A", "stand2_rec", "a" * 40])
def test_good_c_identifiers(name):
    """Valid names pass unchanged."""
    assert check_c_identifier(name, "[drive] name") == name


def test_derived_prefix_may_be_longer():
    """Codegen checks <name>_notch prefixes with a larger limit."""
    long = "a" * 40 + "_notch"
    assert check_c_identifier(long, "prefix", max_length=64) == long
    with pytest.raises(InputError, match="at most 40 characters"):
        check_c_identifier(long, "prefix")


@pytest.mark.parametrize(
    "name", ["", "15hp", "lab-15hp", "lab 15", "int", "while", "_Lab", "a__b", "a" * 41,
             "recgen_x", "lab.15", "läb", "main"],
)  # fmt: skip
def test_bad_c_identifiers(name):
    """Invalid, keyword, reserved or over-long names are refused naming the field."""
    with pytest.raises(InputError, match=r"^\[drive\] name = "):
        check_c_identifier(name, "[drive] name")


# --------------------------------------------------------------------------- multi-mass


def _hand_matrices(inertias, springs, wb, tb):
    """Per-unit J and K matrices from raw SI values: J/GR^2 and K/GR^2 on w_b/T_b."""
    n = len(inertias)
    jm = np.diag([wb * j / (tb * gr**2) for j, gr in inertias])
    km = np.zeros((n, n))
    for a, b, k, gr in springs:
        kpu = wb * k / (tb * gr**2)
        km[a, a] += kpu
        km[b, b] += kpu
        km[a, b] -= kpu
        km[b, a] -= kpu
    return jm, km


def test_chain_with_gearbox_against_independent_eigen():
    """4-inertia chain with a gear: reflection by 1/GR^2 and eigh(K, J) natural frequencies."""
    mm_mod = pytest.importorskip("recgen.models.multimass")
    drive = load_config(DATA / "chain4_gear.toml")
    wb, tb = 500 * 2 * math.pi / 60, 20e3
    inertias = [(400, 1), (50, 1), (80, 0.5), (300, 0.5)]
    springs = [(0, 1, 8e6, 1), (1, 2, 40e6, 0.5), (2, 3, 6e6, 0.5)]
    jm, km = _hand_matrices(inertias, springs, wb, tb)
    mm = drive.multimass
    assert mm is not None
    assert np.allclose(mm.inertias, np.diag(jm), rtol=1e-12, atol=0)
    assert [s.stiffness for s in mm.springs] == pytest.approx(
        [wb * k / (tb * gr**2) for _, _, k, gr in springs], rel=1e-12
    )
    assert mm.springs[0].damping == pytest.approx(wb * 200 / tb, rel=1e-12)
    assert mm.gear_ratios == (1.0, 1.0, 0.5, 0.5) and mm.load_split == (0, 0, 0, 1.0)
    assert mm.sensor_spring == 0 and mm.names == ("motor", "pinion", "wheel", "roll")
    lam = scipy.linalg.eigh(km, jm, eigvals_only=True)
    w_hand = np.sqrt(np.clip(lam, 0, None))
    w_code = mm_mod.natural_frequencies(mm)
    assert w_code[0] == pytest.approx(0.0, abs=1e-3) and w_hand[0] < 1e-3  # rigid-body mode
    assert np.allclose(w_code[1:], w_hand[1:], rtol=1e-9, atol=0)
    assert drive.mechanics.total_inertia == pytest.approx(np.trace(jm), rel=1e-12)
    # the equivalent model's resonance is one of the system's natural frequencies
    assert np.min(np.abs(w_hand - drive.mechanics.resonance)) < 1e-6 * drive.mechanics.resonance


def test_pinion_stand_tree_in_wk2_and_lbf_in():
    """Tree (pinion stand, two roll sets, half the load each), WK^2 and lbf in units."""
    mm_mod = pytest.importorskip("recgen.models.multimass")
    drive = load_config(DATA / "pinion_tree.toml")
    wb, tb = 250 * 2 * math.pi / 60, 150000 * LBF_FT
    wk2 = [(50000, 1), (4000, 1), (3000, 0.58), (900, 0.58), (12000, 0.58), (1000, 0.58),
           (11000, 0.58)]  # fmt: skip
    inertias = [(w * LB_FT2, gr) for w, gr in wk2]
    springs = [(0, 1, 500e6, 1), (1, 2, 900e6, 1), (2, 3, 90e6, 0.58), (3, 4, 300e6, 0.58),
               (2, 5, 100e6, 0.58), (5, 6, 280e6, 0.58)]  # fmt: skip
    springs = [(a, b, k * LBF_IN, gr) for a, b, k, gr in springs]
    jm, km = _hand_matrices(inertias, springs, wb, tb)
    mm = drive.multimass
    assert np.allclose(mm.inertias, np.diag(jm), rtol=1e-12, atol=0)
    assert mm.load_split == (0, 0, 0, 0, 0.5, 0, 0.5)
    lam = scipy.linalg.eigh(km, jm, eigvals_only=True)
    w_hand = np.sqrt(np.clip(lam, 0, None))
    w_code = mm_mod.natural_frequencies(mm)
    assert w_code[0] == pytest.approx(0.0, abs=1e-3) and w_hand[0] < 1e-3  # rigid-body mode
    assert np.allclose(w_code[1:], w_hand[1:], rtol=1e-9, atol=0)
    # reflected load-side inertia: times 1/0.58^2 = 2.97 (domain brief)
    assert 1 / 0.58**2 == pytest.approx(2.97, abs=0.005)
    assert mm.inertias[4] / mm.inertias[1] == pytest.approx(12000 / 4000 / 0.58**2, rel=1e-12)
    assert drive.mechanics.total_inertia == pytest.approx(np.trace(jm), rel=1e-12)


def test_bundled_multimass_example():
    """The pinion-stand example loads; its equivalent model keeps the total inertia (0.71 pu)."""
    pytest.importorskip("recgen.models.multimass")
    drive = load_config(example_config("mill_multimass"))
    wb, tb = 250 * 2 * math.pi / 60, 213.6e3
    kg = [1900, 100, 120] + [j / 0.58**2 for j in (150, 40, 500, 40, 500)]
    assert drive.mechanics.total_inertia == pytest.approx(wb * sum(kg) / tb, rel=1e-12)
    assert drive.mechanics.total_inertia == pytest.approx(0.71, abs=0.005)
    assert drive.notch.frequency == pytest.approx(0.975 * drive.mechanics.resonance, rel=1e-12)


def test_load_shares_within_tolerance_are_normalised():
    """Shares that add up to 1 within the config's tolerance reach the model summing to 1."""
    text = example_config("mill_multimass").read_text()
    text = text.replace("load_share = 0.5 ", "load_share = 0.5000005 ", 1)
    drive = parse_config(text, "shares.toml")
    split = drive.multimass.load_split
    assert sum(split) == pytest.approx(1.0, abs=1e-15)
    assert max(split) == pytest.approx(0.5000005 / 1.0000005, rel=1e-15)
