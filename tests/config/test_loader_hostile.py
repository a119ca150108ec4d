"""Hostile and extreme drive files end at once: exit 2, one sentence naming the field.

The corpus below is the fuzzing report of issue 9 turned into files: unit
expressions that overflow or would evaluate for ever, magnitudes of 1e300 and
1e-300 in every kind of key, 400-digit integers, TOML nested 50 000 deep,
clamps that would make an always-zero REC. Each runs through the CLI entry
point in-process (an escaping exception fails the test) and asserts the exit
status, the field and the fix in the message, and no traceback; a few also
run as ``python -m recgen`` processes, started together. A hypothesis fuzz
of the loader mutates the lab drive's values with hostile ones: the loader
either accepts the file (and then every value is inside its documented
range) or refuses it with an InputError naming the file and a field.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from recgen.cli import main
from recgen.config import SECTION_MODELS, parse_config
from recgen.core import limits
from recgen.core.errors import DesignError, InputError
from recgen.design.delay_margins import MAX_PHASE_POINTS, rhp_roots_exact_delay
from recgen.io.resources import example_config

LAB = example_config("lab_15hp").read_text(encoding="utf-8")
ROOT = Path(__file__).resolve().parents[2]
CONFIG_MD = ROOT / "docs" / "config.md"


def with_value(section: str, key: str, value: str, base: str = LAB) -> str:
    """``base`` with ``[section] key = value`` (TOML text), replacing or adding the key."""
    lines = base.splitlines()
    if f"[{section}]" not in lines:  # an optional section the lab file leaves out
        lines += ["", f"[{section}]"]
    start = lines.index(f"[{section}]")
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("[")), len(lines))
    pattern = re.compile(rf"^#?\s*{re.escape(key)}\s*=")
    for i in range(start + 1, end):
        if pattern.match(lines[i]):
            lines[i] = f"{key} = {value}"
            break
    else:
        lines.insert(start + 1, f"{key} = {value}")
    return "\n".join(lines) + "\n"


BIG_INT = "1" + "0" * 399  # 400 digits

# (id, section, key, TOML value, fragments of the message after the field)
CORPUS = [
    # unit expressions pint would overflow on or evaluate for ever
    ("kHz-power-400", "torque_regulator", "bandwidth", '"200 rad/s*kHz^400"',
     ["the power 400 is beyond the largest read, 10"]),
    ("power-tower", "torque_regulator", "bandwidth", '"200 rad/s*9**9**9"',
     ["a power of a power"]),
    ("power-of-bracket-power", "rec", "dc_block", '"100 rad/(s^5)^5"',
     ["a power of a bracket that holds a power"]),
    ("power-not-a-number", "rec", "sample_time", '"1 ms**(9**9)"',
     ["a power must be a plain number"]),
    ("rpm-times-9-to-9", "drive", "speed_base", '"250 rpm*9**9"',
     ["expected at most 100000 rad/s", "got 1.01426e+10 rad/s"]),
    ("unit-divides-by-zero", "drive", "torque_base", '"6593 lbf*in/0"',
     ["cannot read unit"]),
    ("unit-overflows", "mechanics", "stiffness", '"1 lbf*in/rad*1e200*1e200"',
     ["not finite"]),
    ("long-unit", "mechanics", "damping", '"15 lbf*in*s/rad' + "*in/in" * 12 + '"',
     ["more than the 60 read"]),
    # 400-digit integers in plain-number keys
    ("big-int-gain", "rec", "output_gain", BIG_INT, ["integer beyond 1e300", "400 digits"]),
    ("big-int-q", "rec", "ltr_q", "9" * 1900, ["integer beyond 1e300", "1900 digits"]),
    ("big-int-quantity", "torque_regulator", "bandwidth", BIG_INT, ["a bare number has no unit"]),
    ("int64-ltr-q", "rec", "ltr_q", "9223372036854775807",
     ["expected at most 1e+09", "got 9.22337e+18"]),
    # 1e300 / 1e-300 everywhere
    ("huge-torque-base", "drive", "torque_base", '"1e300 lbf*in"', ["expected at most 1e+09 N*m"]),
    ("tiny-speed-base", "drive", "speed_base", '"1e-300 rpm"', ["expected at least 0.01 rad/s"]),
    ("huge-load-inertia", "mechanics", "load_inertia", '"1e300 lbf*in*s^2"',
     ["expected at most 1e+08 kg*m^2"]),
    ("tiny-motor-inertia", "mechanics", "motor_inertia", '"1e-300 kg*m^2"',
     ["expected at least 1e-09 kg*m^2"]),
    ("huge-bandwidth", "torque_regulator", "bandwidth", '"1e300 rad/s"',
     ["expected at most 100000 rad/s"]),
    ("tiny-delay", "torque_regulator", "delay", '"1e-300 s"', ["0 or 1e-06"]),
    ("tiny-rec-sample-time", "rec", "sample_time", '"1e-300 s"', ["expected at least 1e-06 s"]),
    ("tiny-notch-sample-time", "notch", "sample_time", '"1e-300 ms"',
     ["expected at least 1e-06 s", "got 1e-303 s"]),
    ("huge-ltr-q", "rec", "ltr_q", "1e300", ["expected at most 1e+09"]),
    ("tiny-ltr-q", "rec", "ltr_q", "1e-300", ["expected at least 1e-06"]),
    ("huge-output-gain", "rec", "output_gain", "1e300", ["expected at most 1000"]),
    ("huge-clamp", "rec", "output_clamp", "1e300", ["expected at most 1000"]),
    ("tiny-clamp", "rec", "output_clamp", "1e-300", ["expected at least 0.001"]),
    ("tiny-speed-loop", "speed_regulator", "outer", '"1e-300 rad/s"',
     ["expected at least 0.001 rad/s"]),
    ("huge-notch-frequency", "notch", "frequency", '"1e300 rad/s"',
     ["expected at most 100000 rad/s"]),
]  # fmt: skip


def _run(tmp_path: Path, capsys, text: str, command: str = "inspect") -> tuple[int, str]:
    cfg = tmp_path / "hostile.toml"
    cfg.write_text(text, encoding="utf-8")
    status = main([command, str(cfg)])
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    return status, captured.err


@pytest.mark.parametrize(
    ("case", "section", "key", "value", "needles"), CORPUS, ids=[c[0] for c in CORPUS]
)
def test_corpus(case, section, key, value, needles, tmp_path, capsys):
    """Exit 2; one line naming the file and the field, then what was expected."""
    status, err = _run(tmp_path, capsys, with_value(section, key, value))
    assert status == 2, err
    line = err.strip()
    assert "\n" not in line, line  # one problem, one line
    assert f"hostile.toml: [{section}] {key} = " in line, line
    for needle in needles:
        assert needle in line, (needle, line)


def test_clamp_below_a_few_lsb_of_full_scale_is_refused(tmp_path, capsys):
    """0.01 pu is inside the clamp range, but 1e-5 of a 1000 pu full scale: 0 LSB in q15."""
    text = with_value(
        "rec", "output_full_scale", "1000.0", with_value("rec", "output_clamp", "0.01")
    )
    status, err = _run(tmp_path, capsys, text)
    assert status == 2
    assert "[rec] output_clamp: expected at least 0.001 x output_full_scale = 1 pu" in err


def test_per_unit_model_out_of_range_names_the_mechanics(tmp_path, capsys):
    """Each value in range, but a 1e-3 N m base makes J1 = w_b J1 / T_b = 1.5e5 s."""
    text = with_value("drive", "torque_base", '"1e-3 N*m"')
    status, err = _run(tmp_path, capsys, text)
    assert status == 2
    j1 = 15.707963267948966 * 87.7 * 0.1129848290276167 / 1e-3  # w_b J1 / T_b by hand
    assert j1 > limits.DERIVED["motor inertia J1"].high
    assert "[mechanics]: the two-inertia model's motor inertia J1" in err
    assert f"got {j1:.6g} s" in err


_DEEP = "it holds arrays or tables nested too deeply"


@pytest.mark.parametrize(
    ("case", "text", "needle"),
    [
        ("arrays-50000-deep", "[drive]\nx = " + "[\n" * 50_000 + "]\n" * 50_000, _DEEP),
        ("tables-450-deep", "x = " + "{a=" * 450 + "1" + "}" * 450 + "\n", _DEEP),
        ("int-5000-digits", "[rec]\nltr_q = " + "9" * 5000 + "\n", "line 2 has 5008 characters"),
        ("one-long-line", "x = " + "{a=" * 50_000 + "1" + "}" * 50_000 + "\n", "line 1 has"),
    ],
    ids=lambda v: v if isinstance(v, str) and len(v) < 40 else "",
)
def test_unreadable_toml(case, text, needle, tmp_path, capsys):
    status, err = _run(tmp_path, capsys, text)
    assert status == 2
    assert "hostile.toml: not a drive file: " in err
    assert needle in err


def test_dotted_keys_50000_deep(tmp_path, capsys):
    """tomllib is quadratic in a dotted key's depth (minutes at 50 000): a long line is refused."""
    text = with_value("rec", "a" + ".a" * 50_000, "1")
    line = 1 + next(i for i, s in enumerate(text.splitlines()) if len(s) > 2000)
    status, err = _run(tmp_path, capsys, text)
    assert status == 2
    assert f"hostile.toml: not a drive file: line {line} has 100005 characters (at most 2000" in err
    text = with_value("rec", "a" + ".a" * 500, "1")  # within the line limit: read, then refused
    status, err = _run(tmp_path, capsys, text)
    assert status == 2
    assert "[rec] a: unknown key" in err


def test_exact_delay_root_count_is_bounded():
    """s + 1 + g exp(-s): g = 1e300 used to grow the grid to 24 GB; now a DesignError.

    With g = 2 and delay 1.3 the hand result (2 roots) still holds, so the bound
    does not cut the ordinary case short.
    """
    one = np.array([[-1.0]]), np.array([1.0])
    assert rhp_roots_exact_delay(*one, np.array([-2.0]), 1.3) == 2
    for gain in (1e12, 1e300):
        with pytest.raises(DesignError, match=f"than {MAX_PHASE_POINTS} frequencies follow"):
            rhp_roots_exact_delay(*one, np.array([-gain]), 1.0)


def test_docs_list_every_range():
    """docs/config.md, "Physical ranges", holds exactly the rows of recgen.core.limits."""
    text = CONFIG_MD.read_text(encoding="utf-8")
    section = text.split("\n## Physical ranges\n", 1)[1].split("\n## ", 1)[0]
    rows = [
        tuple(c.strip() for c in line.strip().strip("|").split("|"))
        for line in section.splitlines()
        if line.startswith("| ") and not line.startswith("| field")
    ]
    assert rows == limits.doc_rows()
    for model in limits.RANGES:  # every model named exists and every key is a field of it
        owner = _models()[model]
        assert set(limits.RANGES[model]) <= set(owner.model_fields), model


def _models() -> dict[str, type]:
    from recgen import config

    out = {m.__name__: m for m in (*SECTION_MODELS.values(), *config.MECHANICS_FORMS.values())}
    out["InertiaEntry"], out["SpringEntry"] = config.InertiaEntry, config.SpringEntry
    from recgen.config.simulation import RippleEntry, ScenarioEntry, SimulationSection

    out["RippleEntry"], out["ScenarioEntry"] = RippleEntry, ScenarioEntry
    out["SimulationSection"] = SimulationSection
    return out


def test_subprocesses_end_cleanly(tmp_path):
    """A few of the corpus as real processes (started together): exit 2, no traceback."""
    picks = ["power-tower", "rpm-times-9-to-9", "big-int-gain", "tiny-notch-sample-time"]
    cases = {c[0]: c for c in CORPUS}
    procs = []
    for name in picks:
        _, section, key, value, needles = cases[name]
        cfg = tmp_path / f"{name}.toml"
        cfg.write_text(with_value(section, key, value), encoding="utf-8")
        cmd = [sys.executable, "-m", "recgen", "inspect", str(cfg)]
        procs.append((name, needles, subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)))
    deep = tmp_path / "deep.toml"
    deep.write_text("[drive]\nx = " + "[\n" * 50_000 + "]\n" * 50_000, encoding="utf-8")
    cmd = [sys.executable, "-m", "recgen", "design", str(deep), "-o", str(tmp_path / "d.json")]
    procs.append(("deep", [_DEEP], subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)))
    for name, needles, proc in procs:
        _, err = proc.communicate(timeout=300)  # a guard against a hang, not a speed test
        assert proc.returncode == 2, (name, err)
        assert "Traceback" not in err, (name, err)
        for needle in needles:
            assert needle in err, (name, needle, err)
    assert not (tmp_path / "d.json").exists()


# --------------------------------------------------------------------------- fuzz

_KEYS = [
    (section, key)
    for section, model in SECTION_MODELS.items()
    for key in model.model_fields
    if key not in ("name", "description")
] + [("mechanics", k) for k in ("motor_inertia", "load_inertia", "stiffness", "damping")]

_UNIT_TOKENS = ["rad", "s", "ms", "kHz", "Hz", "rpm", "lbf", "in", "N", "m", "kg", "9", "e300",
                "*", "/", "^", "**", "(", ")", "-", " ", "2", "400", "0", "1e-300"]  # fmt: skip


def _toml(value) -> str:
    """A Python value as TOML text (strings escaped, floats exact)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("nan" if value != value else "inf")
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return str(value)


_number = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e300, -1e300, 1e-300, 5e-324, 0.0, -0.0, 1e308]),
    st.integers(min_value=-(10**400), max_value=10**400),
)
_unit_text = st.lists(st.sampled_from(_UNIT_TOKENS), min_size=1, max_size=12).map("".join)
_quantity = st.builds(lambda n, u: f"{n!r} {u}", _number, _unit_text)
_value = st.one_of(
    _number,
    _quantity,
    _unit_text,
    st.text(max_size=20),
    st.booleans(),
    st.lists(st.one_of(_number, _quantity), max_size=3),
)


@settings(
    max_examples=60,
    database=None,
    phases=[Phase.explicit, Phase.reuse, Phase.generate],
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(st.lists(st.tuples(st.sampled_from(_KEYS), _value), min_size=1, max_size=3))
def test_fuzz_loader(edits):
    """Accepted values are in range; refused ones give one line per problem naming a field."""
    text = LAB
    for (section, key), value in edits:
        text = with_value(section, key, _toml(value), text)
    try:
        tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return  # hypothesis wrote text that is not TOML (the loader's own case is tested above)
    try:
        drive = parse_config(text, "fuzz.toml")
    except InputError as exc:
        lines = str(exc).splitlines()
        first = lines[0]
        if len(lines) > 1:
            assert re.fullmatch(r"\d+ problems in fuzz\.toml:", first), first
            lines = lines[1:]
        for line in lines:
            assert re.match(r"\s*fuzz\.toml: \[\[?[a-z_.]+\]\]?", line), line
        return
    m = drive.mechanics
    for name, bounds in limits.DERIVED.items():
        value = {
            "motor inertia J1": m.motor_inertia,
            "load inertia J2": m.load_inertia,
            "stiffness K": m.stiffness,
            "resonance w0": m.resonance,
            "anti-resonance wz": m.antiresonance,
        }[name]
        assert bounds.problem(value) is None, (name, value)
    tr = drive.torque_regulator
    assert limits.RANGES["TorqueRegulatorSection"]["bandwidth"].problem(tr.bandwidth) is None
    assert limits.RANGES["TorqueRegulatorSection"]["delay"].problem(tr.delay) is None
    rec = limits.RANGES["RecSection"]
    for key in ("sample_time", "output_gain", "output_clamp"):
        assert rec[key].problem(getattr(drive.rec, key)) is None, key
    assert limits.RANGES["NotchSection"]["sample_time"].problem(drive.notch.sample_time) is None
