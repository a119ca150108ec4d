"""The one scenario x compensation loop and its two error policies (simulate.scenario_loop)."""

from __future__ import annotations

import pytest

from recgen.core.errors import DesignError, InputError
from recgen.core.scenarios import BUILTIN_SCENARIOS, Scenario, SimSettings
from recgen.simulate.scenario_loop import RunError, scenario_runs

OWN = Scenario("own", duration=1.0)
SETTINGS = SimSettings(scenarios=(OWN,))
FIRST, SECOND = BUILTIN_SCENARIOS[0].name, BUILTIN_SCENARIOS[1].name


def _run(fail: dict[tuple[str, str], Exception]):
    calls: list[tuple[str, str]] = []

    def run(sc: Scenario, comp: str) -> str:
        calls.append((sc.name, comp))
        if (sc.name, comp) in fail:
            raise fail[sc.name, comp]
        return f"{sc.name}/{comp}"

    return run, calls


def test_every_cell_runs_in_order_scenarios_outer():
    run, calls = _run({})
    cells = list(scenario_runs(SETTINGS, (FIRST, "own"), ("off", "rec"), run))
    assert calls == [(FIRST, "off"), (FIRST, "rec"), ("own", "off"), ("own", "rec")]
    assert [c.result for c in cells] == [f"{a}/{b}" for a, b in calls]


def test_raise_policy_stops_at_the_first_failing_run():
    run, calls = _run({(FIRST, "rec"): DesignError("diverged at t = 0.2 s")})
    with pytest.raises(DesignError, match="diverged"):
        list(scenario_runs(SETTINGS, (FIRST, SECOND), ("off", "rec", "notch"), run))
    assert calls == [(FIRST, "off"), (FIRST, "rec")]


def test_collect_policy_hands_back_a_diverged_run_and_goes_on():
    boom = DesignError("diverged at t = 0.2 s")
    run, calls = _run({(FIRST, "rec"): boom})
    cells = list(scenario_runs(SETTINGS, (FIRST,), ("off", "rec", "notch"), run, "collect"))
    assert calls == [(FIRST, "off"), (FIRST, "rec"), (FIRST, "notch")]
    assert cells[1].result == RunError(boom)
    assert cells[2].result == f"{FIRST}/notch"


def test_collect_policy_skips_a_builtin_scenario_the_drive_cannot_run():
    missing = InputError("[drive] pole_pairs: needed by the ramp's ripple")
    run, calls = _run({(FIRST, "off"): missing})
    cells = list(scenario_runs(SETTINGS, (FIRST, SECOND), ("off", "rec"), run, "collect"))
    # the scenario's other compensations are not tried; the next scenario runs
    assert calls == [(FIRST, "off"), (SECOND, "off"), (SECOND, "rec")]
    assert cells[0].result == RunError(missing) and cells[0].result.skipped_scenario
    assert not RunError(DesignError("diverged")).skipped_scenario


def test_collect_policy_raises_for_the_files_own_scenario():
    run, _ = _run({("own", "off"): InputError("[[simulation.scenario]] own: needs backlash")})
    with pytest.raises(InputError, match="own"):
        list(scenario_runs(SETTINGS, ("own",), ("off",), run, "collect"))
