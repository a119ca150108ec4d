"""Every plausible drive ends in PASS or in a design reason, never in a verification false alarm.

A hypothesis property test draws drives in the ranges of issue 9
(two-inertia and multi-mass, resonance 5-60 Hz, inertia ratio 0.2-5, delay
0-10 ms, torque bandwidth 100-1000 rad/s, sample times 0.25-2 ms, estimator
and compensator dynamics, with and without ``dc_block`` and an effective
``output_clamp``) and runs each through ``recgen build``'s design, emit and
verify stages (tests/support/_drives.py; not the vetting of what runs nor the time
simulation): design, realise and verify every variant that can be realised,
with gcc. The design may fail its
own checks (a loop unstable, a pole beyond Nyquist: exit 1 for a design
reason); a failed verification check on a realised filter fails the test.
Derandomised and few examples, so CI is deterministic and cheap; the drives
it found (and the issue's) are kept in tests/data/ as regression cases.
The design runs without its findings (robustness sweep, chapter-7 margins,
control chart: tests/support/_drives.py), which neither fail a design nor change a
filter, so each drive ends as it would with the full design. The cost is
the design (about 80 % of a drive), not the verification (1000 samples per
stimulus kind already).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from _drives import DriveDraw, drive_toml, outcome
from cinfra import require
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

DATA = Path(__file__).resolve().parents[1] / "data"  # tests/data
REGRESSIONS = (
    "mill_2mw_multimass.toml",
    "drawn_q31_steady_dc_block.toml",
    "drawn_q31_steady_compensator.toml",
    "drawn_q15_fr_high_gain.toml",
)

drives = st.builds(
    DriveDraw,
    multimass=st.booleans(),
    resonance_hz=st.floats(5.0, 60.0),
    inertia_ratio=st.floats(0.2, 5.0),
    total_inertia_s=st.floats(0.3, 2.0),
    delay_ms=st.floats(0.0, 10.0),
    torque_bandwidth=st.floats(100.0, 1000.0),
    rec_sample_ms=st.floats(0.25, 2.0),
    notch_sample_ms=st.floats(0.25, 2.0),
    dynamics=st.sampled_from(["estimator", "compensator"]),
    dc_block=st.booleans(),
    rec_clamp=st.sampled_from([0.67, 2.0]),
    notch_clamp=st.sampled_from([None, 1.0]),
)


def _need_gcc() -> None:
    require("gcc")


def _check(path: Path) -> None:
    result = outcome(path, samples=1000)
    assert result == "pass" or result.startswith("design: "), result
    if result != "pass":  # a design reason names what is wrong and a field to change
        assert any(w in result for w in ("unstable", "Nyquist", "damping", "overflow")), result


@pytest.mark.slow
@settings(
    max_examples=3,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(draw=drives)
def test_plausible_drives_pass_or_fail_for_a_design_reason(draw, tmp_path):
    _need_gcc()
    path = tmp_path / "drawn.toml"
    path.write_text(drive_toml(draw))
    _check(path)


@pytest.mark.parametrize("name", REGRESSIONS)
def test_regression_drives(name):
    _need_gcc()
    _check(DATA / name)
