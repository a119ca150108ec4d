"""Defects fixed at their depth (issue 26, item 2): no traceback where a value inside the
documented ranges used to break a stage."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from recgen.cli import main
from recgen.core import limits
from recgen.io.resources import example_config


def _mill(ratio: str) -> str:
    text = example_config("mill_stand").read_text(encoding="utf-8")
    out = re.sub(
        r"^damping_ratio = 0\.0 .*$", f"damping_ratio = {ratio}", text, count=1, flags=re.M
    )
    assert out != text
    return out


def test_vanishing_damping_ratio_designs_like_zero(tmp_path, capsys):
    """damping_ratio = 1e-300 (a mode within rounding of the axis): the exact-delay check
    falls back to the determinant's phase and every loop verdict equals the undamped one."""
    import json

    docs = []
    for ratio in ("1e-300", "0.0"):
        path = tmp_path / f"m{len(docs)}.toml"
        path.write_text(_mill(ratio), encoding="utf-8")
        rc = main(["design", str(path), "--json", "-q"])
        docs.append((rc, json.loads(capsys.readouterr().out)))
    (rc_tiny, tiny), (rc_zero, zero) = docs
    assert rc_tiny == rc_zero
    keys = ("compensation", "stable", "stable_exact_delay")
    assert [[lp[k] for k in keys] for lp in tiny["loops"]] == [
        [lp[k] for k in keys] for lp in zero["loops"]
    ]
    for a, b in zip(tiny["loops"], zero["loops"], strict=True):
        za, zb = a["min_resonant_damping"], b["min_resonant_damping"]
        assert (za is None) == (zb is None) and (za is None or za == pytest.approx(zb, abs=1e-6))


@pytest.mark.parametrize("variant", ["q31", "q15"])
def test_notch_poles_rounding_onto_one_is_a_design_error(tmp_path, capsys, variant):
    """A notch at 0.05 rad/s sampled at 0.1 ms (w T = 5e-6, both in range): its poles round
    onto z = 1 in the words; exit 1 with a sentence naming notch.sample_time, no traceback."""
    text = example_config("lab_15hp").read_text(encoding="utf-8")
    text = text.replace('frequency = "285 rad/s"', 'frequency = "0.05 rad/s"')
    head = text.index("[notch]")
    text = text[:head] + text[head:].replace('sample_time = "1 ms"', 'sample_time = "0.1 ms"')
    path = tmp_path / "slow_notch.toml"
    path.write_text(text, encoding="utf-8")
    out = tmp_path / "c"
    rc = main(["generate", str(path), "-o", str(out), "--variant", variant, "-q"])
    err = capsys.readouterr().err
    assert rc == 1, err
    assert "Traceback" not in err and "notch.sample_time" in err and "z = 1" in err
    assert not out.exists()


def test_inspect_refuses_an_overdamped_shaft(tmp_path, capsys):
    """inspect runs the design's physical check: a damping that makes the mode overdamped
    (15 lbf in s/rad x 9^9: zeta = 383023 by hand, 15 x 9^9 / (2 sqrt(K Je))) is exit 2."""
    import math

    text = example_config("lab_15hp").read_text(encoding="utf-8")
    text = re.sub(
        r'^damping = "15 lbf\*in\*s/rad".*$',
        'damping = "15 lbf*in*s/rad*9**9"',
        text,
        count=1,
        flags=re.M,
    )
    path = tmp_path / "overdamped.toml"
    path.write_text(text, encoding="utf-8")
    assert main(["inspect", str(path)]) == 2
    err = capsys.readouterr().err
    j1, j2, k = 87.7, 36.9, 2215800.0  # lbf in s^2, lbf in/rad: the ratio has no unit
    zeta = 15 * 9**9 / (2 * math.sqrt(k * j1 * j2 / (j1 + j2)))
    assert "[mechanics] damping" in err and f"{zeta:.6g}" in err and "Traceback" not in err


# --- [simulation] and simulate: bounded everything (issue 26, item 1) ---------------------

_SIM_HOSTILE = (
    # (key = value as TOML, the field the message names, a phrase of the sentence)
    ('plant_rate = "36 MHz"', "[simulation] plant_rate", "at most 6.28319e+06 rad/s"),
    ('speed_regulator_rate = "1e-300 Hz"', "[simulation] speed_regulator_rate", "at least"),
    ('tach_rate = "1e-300 Hz"', "[simulation] tach_rate", "at least 0.628319 rad/s"),
    ('tach_rate = "36 kHz"', "[simulation] tach_rate", "above the plant rate"),
    ("adc_noise = 1e300", "[simulation] adc_noise", "at most 10"),
    ("spike_rate = 1e300", "[simulation] spike_rate", "at most 1e+06 1/s"),
    ("spike_amplitude = 1e300", "[simulation] spike_amplitude", "at most 100"),
    ("tach_pulses_per_rev = 1e300", "[simulation] tach_pulses_per_rev", "at most 1e+07"),
    ("seed = 18446744073709551616", "[simulation] seed", "at most 9223372036854775807"),
    ("[[simulation.ripple]]\nharmonic = 6", "[simulation] ripple[1].amplitude", "is required"),
    (
        "[[simulation.ripple]]\nharmonic = 1e300\namplitude = 0.01",
        "[simulation] ripple[1].harmonic",
        "at most 1000",
    ),
    (
        '[[simulation.scenario]]\nname = "x"\nduration = "1 us"',
        "[simulation] scenario[1].duration",
        "at least 0.001 s",
    ),
)


def _lab_with(simulation: str) -> str:
    return (
        example_config("lab_15hp").read_text(encoding="utf-8") + f"\n[simulation]\n{simulation}\n"
    )


@pytest.mark.parametrize(("entry", "field", "phrase"), _SIM_HOSTILE)
def test_hostile_simulation_values_are_refused_with_the_field(
    tmp_path, capsys, entry, field, phrase
):
    """Each value the fuzz study found running away (or exit 0) is exit 2 naming the field."""
    path = tmp_path / "sim.toml"
    path.write_text(_lab_with(entry), encoding="utf-8")
    out = tmp_path / "out"
    args = ["simulate", str(path), "--compensation", "off", "-o", str(out), "-q"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert field in err and phrase in err and "Traceback" not in err
    assert not out.exists()


def test_simulation_memory_is_estimated_and_refused_before_the_first_step(
    tmp_path, capsys, monkeypatch
):
    """3600 s at 18 kHz streams (recgen.simulate.session): the estimate of the session's peak
    is under 1 GB (benchmarks/bench_simulate_memory.py measures the run: 0.42 GB).
    ``--ideal`` runs the continuous model whole, one run at a time: its largest run holds
    64.8e6 plant steps x 2 x 312 bytes = 40.4 GB, over the 2 GB limit: refused with the
    figure and the fix before any design or run."""
    from recgen.core.scenarios import Scenario, SimSettings
    from recgen.simulate import runner, session

    hour = Scenario("hour", duration=3600.0)
    need, _ = runner.streamed_bytes(SimSettings(), (hour,), ("off", "notch", "rec"))
    assert need < 1e9
    path = tmp_path / "long.toml"
    path.write_text(_lab_with('[[simulation.scenario]]\nname = "hour"\nduration = "3600 s"'))
    calls = []
    real = session.design_filters  # where simulate_runs looks it up
    monkeypatch.setattr(session, "design_filters", lambda *a, **k: calls.append(a) or real(*a, **k))
    args = ["simulate", str(path), "--scenario", "hour", "--ideal", "-o", str(tmp_path / "o")]
    rc = main([*args, "-q"])
    err = capsys.readouterr().err
    assert rc == 2 and calls == [], err
    (quoted,) = re.findall(r"estimated ([0-9.]+) GB at peak", err)
    held = 3600.0 * 18000.0 * 2 * 312  # the hand figure; the process and windows come on top
    assert held / 1e9 <= float(quoted) <= held / 1e9 + 1.5, err
    assert "limit of 2 GB" in err and "without --ideal" in err


_SIM_TABLES = {  # model -> (TOML before the key, how the message names the key)
    "SimulationSection": ("", "[simulation] {key}"),
    "ScenarioEntry": ('[[simulation.scenario]]\nname = "x"\n', "[simulation] scenario[1].{key}"),
    "RippleEntry": ("[[simulation.ripple]]\n", "[simulation] ripple[1].{key}"),
}
_SIM_KEYS = [(m, k) for m in _SIM_TABLES for k in sorted(limits.RANGES[m])]


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    where=st.sampled_from(_SIM_KEYS),
    value=st.one_of(
        st.floats(allow_nan=True, allow_infinity=True),
        st.sampled_from([0.0, -1.0, 1e-300, 1e300, 2.0**64]),
        st.integers(-(2**70), 2**70),
    ),
)
def test_fuzzed_simulation_values_end_in_exit_0_or_2_naming_the_field(
    tmp_path_factory, where, value
):
    """Any number for any ranged key of [simulation], [[simulation.scenario]] or
    [[simulation.ripple]]: inspect exits 0 only inside the range (``limits.RANGES``), else 2
    with the key named and an "expected ..." sentence; never a traceback. (A plant rate the
    regulator's rate does not divide names that rate instead.)"""
    import io
    from contextlib import redirect_stderr, redirect_stdout

    model, key = where
    head, label = _SIM_TABLES[model]
    bounds = limits.RANGES[model][key]
    unit = {"rad/s": " rad/s", "s": " s"}.get(bounds.unit, "")
    is_int = key == "seed"
    if is_int and not isinstance(value, int):
        value = int(value) if math.isfinite(value) else 0
    if is_int:
        text = str(value)
    elif unit:
        text = f'"{float(value)!r}{unit}"'
    else:
        text = _toml_float(float(value))
    extra = "amplitude = 0.01\n" if model == "RippleEntry" else ""
    path = tmp_path_factory.mktemp("fz") / "f.toml"
    path.write_text(_lab_with(f"{head}{extra}{key} = {text}"), encoding="utf-8")
    err = io.StringIO()
    with redirect_stderr(err), redirect_stdout(io.StringIO()):
        rc = main(["inspect", str(path)])
    msg = err.getvalue()
    assert "Traceback" not in msg
    inside = bounds.problem(value if is_int else float(value)) is None
    if rc == 0:
        assert inside, (key, value)
        return
    assert rc == 2, msg
    if key == "plant_rate" and inside:
        assert "[simulation] " in msg and "whole multiple" in msg, msg
    else:
        assert f"{label.format(key=key)} = " in msg and ": expected " in msg, msg


def _toml_float(x: float) -> str:
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return repr(x)


# --- identify: every trace held like the drive file (issue 26, item 1) --------------------

_N = 1200


def _trace_columns() -> dict:
    rng = np.random.default_rng(5)
    return {
        "time": np.arange(_N) * 1e-3,
        "torque_reference": rng.normal(0.0, 0.05, _N),
        "shaft_torque": rng.normal(0.2, 0.05, _N),
        "motor_speed": 0.5 + rng.normal(0.0, 0.01, _N),
    }


def _write_trace(path, cols, header=None):
    rows = np.column_stack(list(cols.values()))
    body = "\n".join(",".join(repr(float(v)) for v in r) for r in rows)
    path.write_text(",".join(header or list(cols)) + "\n" + body + "\n", encoding="utf-8")
    return path


_BASES = {"speed_base": 150.0 * 2.0 * math.pi / 60.0, "torque_base": 745.0}


@pytest.mark.parametrize(
    ("case", "needles"),
    [
        ("time_ms_on_seconds", ["column 'time'", "1e-06 s", "[ms] header on data in seconds"]),
        ("step_1e-300", ["column 'time'", "1e-300 s", "1e-05 to 1 s"]),
        ("zero_rpm", ["column 'motor_speed'", "[0*rpm]", "positive"]),
        ("huge_rpm", ["column 'motor_speed'", "[1e300*rpm]", "6.66667e+297 pu"]),
        ("negative_rpm", ["column 'motor_speed'", "[-rpm]", "-0.00666667 pu"]),
        ("header_only", ["header line 1 but no data rows"]),
        ("nan_cell", ["line 9", "column 'shaft_torque' is nan"]),
        ("empty_speed_flag", ["--speed ''", "write a column name"]),
    ],
)
def test_malformed_traces_are_refused_naming_the_column(tmp_path, case, needles):
    """The fuzz study's traces: each an InputError naming the column, no numpy repr.

    1 rpm over 150 rpm is 1/150 = 0.00666667 pu; 1e300 rpm: 6.67e297 pu (by hand)."""
    from recgen.core.errors import InputError
    from recgen.identify.traces import read_trace

    cols, header, flags = _trace_columns(), None, {}
    names = list(cols)
    if case == "time_ms_on_seconds":
        header = ["time [ms]", *names[1:]]
    elif case == "step_1e-300":
        cols["time"] = np.arange(_N) * 1e-300
    elif case in ("zero_rpm", "huge_rpm", "negative_rpm"):
        unit = {"zero_rpm": "0*rpm", "huge_rpm": "1e300*rpm", "negative_rpm": "-rpm"}[case]
        header = [*names[:3], f"motor_speed [{unit}]"]
    elif case == "nan_cell":
        cols["shaft_torque"] = np.where(np.arange(_N) == 7, np.nan, cols["shaft_torque"])
    elif case == "empty_speed_flag":
        flags = {"speed": ""}
    path = _write_trace(tmp_path / "t.csv", cols, header)
    if case == "header_only":
        path.write_text(",".join(names) + "\n", encoding="utf-8")
    with pytest.raises(InputError) as exc:
        read_trace(path, flags, _BASES)
    text = str(exc.value)
    assert all(n in text for n in needles), text
    assert "np." not in text


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom"])
def test_a_device_is_refused_from_its_first_bytes(device, tmp_path, capsys):
    """An endless binary stream is refused after its first 64 KiB (a NUL byte), exit 2."""
    import os

    if not os.path.exists(device):
        pytest.skip(f"no {device}")
    assert main(["identify", device, "-o", str(tmp_path / "id.toml")]) == 2
    err = capsys.readouterr().err
    assert "not a text file" in err and device in err and "Traceback" not in err


def test_a_trace_over_the_size_limit_is_refused_before_it_is_read(tmp_path, monkeypatch):
    """A file over MAX_TRACE_BYTES (the 10^7-row, 560 MB trace of the study) is refused by its
    size with the figure; one under it is parsed in chunks of 65536 rows."""
    from recgen.core.errors import InputError
    from recgen.identify import traces

    path = _write_trace(tmp_path / "t.csv", _trace_columns())
    size = path.stat().st_size
    monkeypatch.setattr(traces, "MAX_TRACE_BYTES", size - 1)
    with pytest.raises(InputError, match=rf"{size / 1e6:.4g} MB, over the"):
        traces.read_trace(path)
    monkeypatch.setattr(traces, "MAX_TRACE_BYTES", size)
    monkeypatch.setattr(traces, "_CHUNK_ROWS", 100)  # 12 chunks: same values as one
    tr = traces.read_trace(path)
    np.testing.assert_array_equal(tr.speed, _trace_columns()["motor_speed"])


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    unit=st.one_of(
        st.sampled_from(["s", "ms", "rpm", "0*rpm", "-rpm", "1e300*rpm", "", " ", "pu", "%"]),
        st.text(max_size=12),
    ),
    column=st.sampled_from(["time", "torque_reference", "shaft_torque", "motor_speed"]),
    cell=st.one_of(
        st.none(),
        st.sampled_from(["nan", "inf", "-inf", "", "1e400", "x", "1,2", "\x00"]),
        st.floats(allow_nan=True).map(repr),
    ),
    row=st.integers(0, _N - 1),
    cut=st.integers(0, _N + 5),
)
def test_fuzzed_traces_end_in_a_trace_or_an_input_error(
    tmp_path_factory, unit, column, cell, row, cut
):
    """A mutated header unit, one mutated cell and a truncation: read_trace returns a Trace
    or raises InputError (exit 2) with the file named and no numpy repr; nothing else."""
    from recgen.core.errors import InputError
    from recgen.identify.traces import read_trace

    cols = _trace_columns()
    names = list(cols)
    header = [f"{n} [{unit}]" if n == column else n for n in names]
    lines = [",".join(repr(float(v)) for v in r) for r in np.column_stack(list(cols.values()))]
    if cell is not None:
        cells = lines[row].split(",")
        cells[names.index(column)] = cell
        lines[row] = ",".join(cells)
    path = tmp_path_factory.mktemp("tr") / "t.csv"
    path.write_text(",".join(header) + "\n" + "\n".join(lines[:cut]) + "\n", encoding="utf-8")
    try:
        read_trace(path, {}, _BASES)
    except InputError as exc:
        assert str(path) in str(exc) and "np." not in str(exc)


# --- design: a long delay in the sampled loops (issue 26, item 2) -------------------------


def test_delay_line_response_is_a_triangular_solve_not_a_dense_one(monkeypatch):
    """A 100-sample delay line (a nilpotent chain: its eigenvectors are degenerate) takes
    the Schur path of sampled._response: no n^3 solve per frequency (a 100 ms delay took
    59 s in batched dense solves), and the response equals the closed form
    sum_k z^-(k+1) c N^k b of the shift chain to 1e-12."""
    from recgen.design import sampled

    n = 100
    a = np.diag(np.ones(n - 1), -1)  # x[k+1] = x[k] shifted: the delay line
    b = np.zeros(n)
    b[0] = 1.0
    c = np.zeros(n)
    c[-1] = 1.0
    z = np.exp(1j * np.linspace(0.01, 3.1, 400))
    solves = []
    real = np.linalg.solve
    monkeypatch.setattr(np.linalg, "solve", lambda m, r: solves.append(np.shape(m)) or real(m, r))
    h = sampled._response(a, b, c)(z)
    assert all(len(s) < 3 for s in solves)  # no batch of n x n systems
    np.testing.assert_allclose(h, z ** (-n), rtol=1e-12)  # the input leaves after n steps


# --- faults in the scratch folder (issue 26, item 3) --------------------------------------


@pytest.mark.parametrize(
    ("error", "sentence"), [(28, "No space left on device"), (13, "Permission denied")]
)
def test_a_full_or_forbidden_scratch_folder_is_exit_2_naming_it(
    tmp_path, monkeypatch, error, sentence
):
    """ENOSPC (28) or EACCES (13) while build's verification writes its scratch files: an
    InputError (exit 2) naming TMPDIR and the fix, the scratch folder removed."""
    import os
    import tempfile

    from recgen.core.errors import InputError
    from recgen.stages import verify_emitted

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    real = type(tmp_path).write_text

    def failing(self, *a, **k):
        if str(self).startswith(str(tmp_path)):
            raise OSError(error, os.strerror(error), str(self))
        return real(self, *a, **k)

    monkeypatch.setattr(type(tmp_path), "write_text", failing)
    with pytest.raises(InputError) as exc:
        verify_emitted({"f64": {"x.c": "int x;\n"}})
    text = str(exc.value)
    assert f"the scratch folder {tmp_path}" in text and sentence in text and "TMPDIR" in text
    assert list(tmp_path.iterdir()) == []  # the scratch folder went with the error


def test_simulation_kernel_scratch_carries_the_pid_and_dead_runs_are_swept(tmp_path, monkeypatch):
    """The simulate kernel compiles in recgen-sim-<pid>-*; a folder of a dead pid is removed
    by the next run, one of a live pid (this process) is left alone; a full TMPDIR is an
    InputError naming it."""
    import os
    import subprocess
    import sys
    import tempfile

    from recgen.core.errors import InputError
    from recgen.io.swap import scratch_prefix
    from recgen.simulate import kernel

    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        capture_output=True,
        text=True,
        check=True,
    )
    stale = tmp_path / f"recgen-sim-{int(dead.stdout)}-abc123"
    stale.mkdir()
    live = tmp_path / f"{scratch_prefix('sim')}keep"
    live.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    monkeypatch.setattr(kernel, "_CACHE", {})
    monkeypatch.setattr(kernel, "_TMP", [])
    kernel._compiled(None, None, "f64")  # the loop without a filter: compiles the kernel only
    names = sorted(p.name for p in tmp_path.iterdir())
    assert stale.name not in names and live.name in names
    assert any(n.startswith(f"recgen-sim-{os.getpid()}-") and n != live.name for n in names)
    monkeypatch.setattr(kernel, "_CACHE", {})
    real = tempfile.TemporaryDirectory

    def full(*a, **k):
        raise OSError(28, os.strerror(28))

    monkeypatch.setattr(tempfile, "TemporaryDirectory", full)
    with pytest.raises(InputError, match=rf"scratch folder {tmp_path} .*No space left"):
        kernel._compiled(None, None, "f64")
    monkeypatch.setattr(tempfile, "TemporaryDirectory", real)


# --- -DRECGEN_CHECK_BOUNDS: a proof the target can check (issue 26, item 4) ---------------

_BOUNDS_MAIN = r"""
#include <stdio.h>
#include "lab_15hp_rec.h"
int main(void)
{
    lab_15hp_rec_state_t s;
    unsigned long long r = 88172645463325252ull; /* xorshift64: full-scale +/- words */
    lab_15hp_rec_init(&s);
    for (int i = 0; i < 8002; ++i) {
        r ^= r << 13; r ^= r >> 7; r ^= r << 17;
        printf("%ld\n", (long)lab_15hp_rec_step(&s, (r >> 63) ? INT32_MAX : -INT32_MAX));
    }
#ifdef RECGEN_CHECK_BOUNDS
    printf("flag %u\n", (unsigned)recgen_bounds_error);
#endif
    return 0;
}
"""


def test_check_bounds_flags_a_wrong_proof_that_the_default_build_passes_silently(tmp_path):
    """The lab REC in q31 (both sections _nosat), its second section's numerator scaled by
    1.05 with _nosat kept: the proof no longer holds. Under -DRECGEN_CHECK_BOUNDS the flag
    recgen_bounds_error is raised and the words are those of the default build; the default
    build has no flag and its words differ from the saturating steps' (the wrap the proof
    ruled out); the true coefficients leave the flag at 0."""
    import subprocess

    from cinfra import require

    from recgen.config import load_config
    from recgen.pipeline import emit_variant, make_build

    require("gcc")
    build = make_build(load_config(example_config("lab_15hp")), ("q31",), vet=False, roles=("rec",))
    files = emit_variant(build, "q31")
    for name, text in files.items():
        (tmp_path / name).write_text(text, encoding="utf-8")
    source = files["lab_15hp_rec.c"]
    assert source.count("_step_nosat(") == 2

    def scaled(m):
        return f"{round(int(m.group(1)) * 1.05)}, /* s1 {m.group(2)}"

    wrong = re.sub(r"(-?\d+), /\* s1 (b[012])", scaled, source)
    assert wrong.count("/* s1 b") == 3 and wrong != source
    (tmp_path / "wrong.c").write_text(wrong, encoding="utf-8")
    (tmp_path / "wrong_sat.c").write_text(wrong.replace("_step_nosat(", "_step("), "utf-8")
    (tmp_path / "main.c").write_text(_BOUNDS_MAIN, encoding="utf-8")

    def run(src: str, *flags: str) -> tuple[list[str], str | None]:
        exe = tmp_path / f"{src}{''.join(flags)}".replace("-", "_").replace(".", "_")
        cmd = ["gcc", "-O2", "-std=c99", *flags, "-I", str(tmp_path), str(tmp_path / "main.c")]
        subprocess.run([*cmd, str(tmp_path / src), "-o", str(exe)], check=True)
        lines = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
        words = lines.split()
        flag = words[-1] if words[-2:-1] == ["flag"] else None
        return (words[:-2] if flag is not None else words), flag

    chk = "-DRECGEN_CHECK_BOUNDS"
    right, right_flag = run("lab_15hp_rec.c", chk)
    assert right_flag == "0" and right == run("lab_15hp_rec.c")[0]
    caught, flag = run("wrong.c", chk)
    silent, none = run("wrong.c")
    saturated, _ = run("wrong_sat.c")
    assert flag == "1" and none is None
    assert caught == silent  # the check reads, never changes a word
    differ = sum(a != b for a, b in zip(silent, saturated, strict=True))
    assert len(silent) == 8002 and differ > 0  # wrapped words the default build passes


def test_hostile_figures_table_holds_no_traceback():
    """benchmarks/results_hostile.md (python benchmarks/bench_hostile.py): every surface's
    row, its cases the sum of its outcomes, and no case in 'other' (a traceback)."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "benchmarks" / "results_hostile.md").read_text()
    rows = [line.strip("|").split("|") for line in text.splitlines() if line.startswith("| `")]
    rows += [
        line.strip("|").split("|")
        for line in text.splitlines()
        if line.startswith(("| CSV", "| command-line"))
    ]
    assert len(rows) == 4
    for name, cases, ok, refused, other in ([c.strip() for c in r] for r in rows):
        assert int(cases) == int(ok) + int(refused) + int(other) and int(other) == 0, name


def test_sigterm_while_the_old_tree_is_removed_waits_for_the_removal(tmp_path, monkeypatch):
    """A SIGTERM that arrives after the swap, while the old tree (now in .out.tmp-<pid>-*) is
    removed, is held until the removal ends: the run then stops (the handler's exception),
    the new tree is whole and no scratch folder is left (2 of 18 kill trials left one)."""
    import os
    import shutil
    import signal

    from recgen.io import atomic

    class Terminated(Exception):
        pass

    def handler(signum, frame):
        raise Terminated(signum)

    out = tmp_path / "out"
    atomic.write_tree(
        out, {"manifest.json": '{"recgen_version": "x", "files": {"a": ""}}', "a": "1"}
    )
    real = shutil.rmtree
    sent = []

    def rmtree_with_signal(path, *a, **k):
        if not sent and ".out.tmp-" in str(path):
            sent.append(path)
            os.kill(os.getpid(), signal.SIGTERM)  # arrives in the middle of the removal
        return real(path, *a, **k)

    previous = signal.signal(signal.SIGTERM, handler)
    monkeypatch.setattr(atomic.shutil, "rmtree", rmtree_with_signal)
    try:
        with pytest.raises(Terminated):
            atomic.write_tree(
                out, {"manifest.json": '{"recgen_version": "x", "files": {}}\n', "b": "2"}
            )
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert sent  # the signal came during the removal of the old tree
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert sorted(p.name for p in out.iterdir()) == ["b", "manifest.json"]


@pytest.mark.parametrize("rate", [0.0, math.nan, 1e12, -18000.0])
def test_the_python_api_refuses_a_plant_rate_the_file_cannot_hold(rate):
    """run_scenario's settings need not come from a file: check_budget refuses a plant rate of
    0, NaN, 1e12 Hz or below 0 (InputError, no ZeroDivisionError or 10^12-step allocation)."""
    from recgen.core.errors import InputError
    from recgen.core.scenarios import Scenario, SimSettings
    from recgen.simulate.runner import check_budget

    with pytest.raises(InputError, match="plant_rate"):
        check_budget(SimSettings(plant_rate_hz=rate), (Scenario("x"),), ("off",))
    check_budget(SimSettings(), (Scenario("x"),), ("off", "rec"))  # the defaults pass


def test_simulation_time_is_estimated_and_refused_before_the_first_step(
    tmp_path, capsys, monkeypatch
):
    """Two hours at 1 MHz (duration and plant rate at their documented maxima) for off,
    notch and REC are 2.16e10 plant steps: at the C kernel's measured 3e6 steps/s, 120 min
    of wall time, over the 60 min limit: refused with the estimate and the fix before any
    design or run. An hour at the default 18 kHz is 1.94e8 steps, about 1.1 min: it runs."""
    from recgen.core.errors import InputError
    from recgen.core.scenarios import Scenario, SimSettings
    from recgen.simulate import runner, session

    hour = Scenario("hour", duration=3600.0)
    runner.check_session_time(SimSettings(), (hour,), ("off", "notch", "rec"))  # passes
    path = tmp_path / "fast.toml"
    hours = "".join(f'[[simulation.scenario]]\nname = "{n}"\nduration = "1 h"\n' for n in "ab")
    path.write_text(_lab_with(f'plant_rate = "1 MHz"\n{hours}'))
    calls = []
    real = session.design_filters  # where simulate_runs looks it up
    monkeypatch.setattr(session, "design_filters", lambda *a, **k: calls.append(a) or real(*a, **k))
    args = ["simulate", str(path), "--scenario", "a", "--scenario", "b"]
    rc = main([*args, "-o", str(tmp_path / "o"), "-q"])
    err = capsys.readouterr().err
    assert rc == 2 and calls == [], err
    steps = 2 * 3 * 3600.0 * 1e6
    assert f"6 run(s) at plant_rate 1e+06 Hz are {steps:.3g} plant steps" in err, err
    assert f"an estimated {steps / 3e6 / 60:.3g} min" in err and "limit of 60 min" in err
    assert "lower plant_rate" in err
    assert not (tmp_path / "o").exists()
    # --ideal steps in Python, 8e4 steps/s: two hours at 18 kHz for three compensations are
    # 3.89e8 steps, 81 min: refused, where the C kernel would take 2.2 min
    two = (hour, Scenario("again", duration=3600.0))
    runner.check_session_time(SimSettings(), two, ("off", "notch", "rec"))
    with pytest.raises(InputError, match=r"an estimated 81 min at about 8e\+04 steps/s"):
        runner.check_session_time(SimSettings(), two, ("off", "notch", "rec"), ideal=True)
    # the spy sees the design of a session that runs (so calls == [] above can fail)
    short = ["simulate", "--scenario", "load_step", "--compensation", "rec", "--no-plots"]
    assert main([*short, "-o", str(tmp_path / "ok"), "-q"]) == 0
    assert len(calls) == 1
