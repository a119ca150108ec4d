"""Malformed drive files: each exits 2 with a message naming the field, never a traceback.

The whole table runs through the CLI entry point in-process (``recgen.cli.main``,
so an escaping exception fails the test); a sample of it also runs as
``python -m recgen inspect BAD.toml`` subprocesses, started together so the
interpreter start-up (about 2 s each) is paid in parallel.
"""

import subprocess
import sys
from pathlib import Path

import pytest

from recgen.cli import main
from recgen.config import load_config, parse_config
from recgen.core.errors import InputError
from recgen.io.resources import example_config

LAB = example_config("lab_15hp").read_text(encoding="utf-8")
DATA = Path(__file__).resolve().parents[1] / "data"
CHAIN = (DATA / "chain4_gear.toml").read_text(encoding="utf-8")
STATS = LAB.replace('motor_inertia = "87.7 lbf*in*s^2"\n', 'resonance = "292 rad/s"\n', 1).replace(
    'load_inertia = "36.9 lbf*in*s^2"   # the dynamometer\n', 'antiresonance = "245 rad/s"\n'
)
STATS = STATS.replace('stiffness = "2215800 lbf*in/rad"', "inertia = 0.297", 1).replace(
    'damping = "15 lbf*in*s/rad" ', "damping_ratio = 0.0 ", 1
)


def edit(base: str, old: str, new: str) -> str:
    """``base`` with the first ``old`` replaced by ``new`` (``old`` must be there)."""
    assert old in base, old
    return base.replace(old, new, 1)


# (id, file text, substrings the message must contain: the field first)
CASES = [
    ("stiffness-in-rpm", edit(LAB, '"2215800 lbf*in/rad"', '"2215800 rpm"'),
     ["[mechanics] stiffness", "got a speed"]),
    ("stiffness-without-rad", edit(LAB, '"2215800 lbf*in/rad"', '"2215800 lbf*in"'),
     ["[mechanics] stiffness", "/rad"]),
    ("negative-inertia", edit(LAB, '"87.7 lbf*in*s^2"', '"-87.7 lbf*in*s^2"'),
     ["[mechanics] motor_inertia", "positive"]),
    ("zero-stiffness", edit(LAB, '"2215800 lbf*in/rad"', '"0 lbf*in/rad"'),
     ["[mechanics] stiffness", "positive"]),
    ("antiresonance-above-resonance", edit(STATS, '"245 rad/s"', '"300 rad/s"'),
     ["[mechanics] antiresonance", "below the resonance"]),
    ("antiresonance-equal-resonance", edit(STATS, '"245 rad/s"', '"292 rad/s"'),
     ["[mechanics] antiresonance"]),
    ("other-rate-above-bandwidth",
     edit(LAB, 'outer = "10 rad/s"',
          'outer = "10 rad/s"\nother_rates = [["300 rad/s", "5 rad/s"]]'),
     ["[speed_regulator] other_rates[0]", "below the torque regulator bandwidth"]),
    ("delay-too-long", edit(LAB, 'delay = "7.4 ms"', 'delay = "150 ms"'),
     ["[torque_regulator] delay", "0.1 s"]),
    ("delay-bare-number", edit(LAB, 'delay = "7.4 ms"', "delay = 8"),
     ["[torque_regulator] delay", "unit"]),
    ("unknown-unit", edit(LAB, '"200 rad/s"', '"200 rmp"'),
     ["[torque_regulator] bandwidth", "did you mean 'rpm'"]),
    ("nan-quantity", edit(LAB, '"200 rad/s"', '"nan rad/s"'),
     ["[torque_regulator] bandwidth", "NaN"]),
    ("nan-number", edit(LAB, "target_damping = 0.25", "target_damping = nan"),
     ["[rec] target_damping", "NaN"]),
    ("inf-number", edit(LAB, "output_gain = 0.55", "output_gain = inf"),
     ["[rec] output_gain", "infinity"]),
    ("damping-target-above-1", edit(LAB, "target_damping = 0.25", "target_damping = 1.2"),
     ["[rec] target_damping", "below 1"]),
    ("damping-target-zero", edit(LAB, "target_damping = 0.25", "target_damping = 0"),
     ["[rec] target_damping", "positive"]),
    ("unknown-key", edit(LAB, 'damping = "15', 'dampning = "15'),
     ["[mechanics] dampning", "did you mean 'damping'"]),
    ("unknown-section", edit(LAB, "[rec]", "[recc]"),
     ["[recc]", "did you mean [rec]"]),
    ("name-not-identifier", edit(LAB, 'name = "lab_15hp"', 'name = "15hp lab"'),
     ["[drive] name", "C identifier"]),
    ("name-c-keyword", edit(LAB, 'name = "lab_15hp"', 'name = "int"'),
     ["[drive] name", "C keyword"]),
    ("name-too-long", edit(LAB, 'name = "lab_15hp"', f'name = "{"x" * 41}"'),
     ["[drive] name", "40 characters"]),
    ("pade-order-4", edit(LAB, "pade_order = 2", "pade_order = 4"),
     ["[torque_regulator] pade_order", "3"]),
    ("outer-above-inner", edit(LAB, 'outer = "10 rad/s"', 'outer = "30 rad/s"'),
     ["[speed_regulator] outer", "below inner"]),
    ("speed-type-unknown", edit(LAB, 'type = "conventional"', 'type = "pid"'),
     ["[speed_regulator] type", "work_torque"]),
    ("notch-zn-above-z0", edit(LAB, "numerator_damping = 0.0", "numerator_damping = 0.3"),
     ["[notch] numerator_damping", "zn < z0"]),
    ("notch-preset-and-damping", edit(LAB, 'frequency = "285 rad/s"', 'preset = "hard"'),
     ["[notch] numerator_damping", "not both"]),
    ("rec-sample-time-zero",
     edit(LAB, 'sample_time = "1 ms"\ntarget', 'sample_time = "0 s"\ntarget'),
     ["[rec] sample_time", "positive"]),
    ("notch-sample-time-long",
     edit(LAB, '# z0\nsample_time = "1 ms"', '# z0\nsample_time = "0.2 s"'),
     ["[notch] sample_time", "0.1 s"]),
    ("missing-speed-base", edit(LAB, 'speed_base = "150 rpm"', ""),
     ["[drive] speed_base", "missing"]),
    ("speed-base-in-lbf", edit(LAB, 'speed_base = "150 rpm"', 'speed_base = "150 lbf"'),
     ["[drive] speed_base", "got a force"]),
    ("ltr-q-text", edit(LAB, "ltr_q = 100 ", 'ltr_q = "lots" '),
     ["[rec] ltr_q", '"auto"']),
    ("dynamics-unknown", edit(LAB, 'dynamics = "estimator"', 'dynamics = "observer"'),
     ["[rec] dynamics", "compensator"]),
    ("wk2-in-lbf", edit(LAB, '"87.7 lbf*in*s^2"', '"1000 lbf*ft^2"'),
     ["[mechanics] motor_inertia", "for WK^2 write lb*ft^2"]),
    ("mixed-mechanics-forms",
     edit(LAB, "[torque_regulator]", 'resonance = "3 rad/s"\n[torque_regulator]'),
     ["[mechanics] resonance", "statistics form"]),
    ("missing-section", edit(LAB, "[torque_regulator]", "[torque_regulatorz]"),
     ["[torque_regulator]", "missing section"]),
    ("not-toml", edit(LAB, 'name = "lab_15hp"', "name = lab_15hp"),
     ["not valid TOML", "line"]),
    ("number-with-commas", edit(LAB, '"2215800 lbf*in/rad"', '"2,215,800 lbf*in/rad"'),
     ["[mechanics] stiffness", "commas"]),
    ("multimass-two-sensors",
     edit(CHAIN, 'stiffness = "6e6 N*m/rad"', 'stiffness = "6e6 N*m/rad"\nsensor = true'),
     ["[[mechanics.spring]] sensor", "exactly one"]),
    ("multimass-load-shares", edit(CHAIN, "load_share = 1.0", "load_share = 0.8"),
     ["[[mechanics.inertia]] load_share", "adding up to 1"]),
    ("multimass-unknown-name",
     edit(CHAIN, 'between = ["wheel", "roll"]', 'between = ["wheel", "rol"]'),
     ["[[mechanics.spring]] #3 between", "did you mean 'roll'"]),
    ("multimass-loop", CHAIN + '\n[[mechanics.spring]]\nbetween = ["roll", "motor"]\n'
     'stiffness = "1e6 N*m/rad"\n',
     ["[[mechanics.spring]] #4 between", "loop"]),
    ("multimass-gear-unstated", edit(CHAIN, 'stiffness = "40e6 N*m/rad"\ngear_ratio = 0.5',
                                     'stiffness = "40e6 N*m/rad"'),
     ["[[mechanics.spring]] #2 gear_ratio", "different speeds"]),
    ("multimass-unknown-key", edit(CHAIN, "load_share = 1.0", "load_shares = 1.0"),
     ["[[mechanics.inertia]] #4 load_shares", "did you mean 'load_share'"]),
]  # fmt: skip


def test_table_is_large_enough():
    """The issue asks for at least 15 malformed configurations (the brief 20)."""
    assert len(CASES) >= 20
    assert len({c[0] for c in CASES}) == len(CASES)


@pytest.mark.parametrize(("case", "text", "needles"), CASES, ids=[c[0] for c in CASES])
def test_cli_exits_2_naming_the_field(case, text, needles, tmp_path, capsys):
    """``recgen inspect BAD.toml``: exit 2, file and field named, no traceback, no output."""
    path = tmp_path / f"{case}.toml"
    path.write_text(text, encoding="utf-8")
    assert main(["inspect", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert "Traceback" not in err
    assert err.startswith("recgen inspect: error: ")
    assert str(path) in err
    for needle in needles:
        assert needle in err, f"{needle!r} not in {err!r}"


def test_every_problem_is_listed_at_once():
    """Several mistakes give one error with one line each, in section order."""
    text = edit(LAB, 'name = "lab_15hp"', 'name = "int"')
    text = edit(text, '"200 rad/s"', '"200 rmp"')
    text = edit(text, "target_damping = 0.25", "target_damping = 2")
    with pytest.raises(InputError) as info:
        parse_config(text, "bad.toml")
    lines = str(info.value).splitlines()
    assert lines[0] == "3 problems in bad.toml:"
    assert [line.split("]")[0].strip() for line in lines[1:]] == [
        "bad.toml: [drive",
        "bad.toml: [torque_regulator",
        "bad.toml: [rec",
    ]


def test_unreadable_files(tmp_path):
    """Missing file, a directory, non-UTF-8 bytes: InputError naming the path."""
    for path, needle in (
        (tmp_path / "nope.toml", "no such file"),
        (tmp_path, "is a directory"),
    ):
        with pytest.raises(InputError, match=needle):
            load_config(path)
    latin = tmp_path / "latin.toml"
    latin.write_bytes(b'[drive]\nname = "caf\xe9"\n')
    with pytest.raises(InputError, match="not UTF-8"):
        load_config(latin)


SUBPROCESS_SAMPLE = ("stiffness-in-rpm", "unknown-key", "multimass-loop")


def test_subprocess_exits_2_without_traceback(tmp_path):
    """``python -m recgen inspect BAD.toml`` in real processes: exit 2, field, no traceback."""
    table = {c[0]: c for c in CASES}
    procs = []
    for case in SUBPROCESS_SAMPLE:
        _, text, needles = table[case]
        path = tmp_path / f"{case}.toml"
        path.write_text(text, encoding="utf-8")
        proc = subprocess.Popen(
            [sys.executable, "-m", "recgen", "inspect", str(path)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=tmp_path,
        )
        procs.append((case, proc, needles))
    for case, proc, needles in procs:
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 2, (case, err)
        assert out == "" and "Traceback" not in err, (case, err)
        for needle in needles:
            assert needle in err, (case, needle, err)
