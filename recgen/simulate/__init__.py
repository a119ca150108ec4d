"""Closed-loop time simulation with the generated filter C in the loop (``recgen simulate``).

Layout, in the order a run goes through it:

* :mod:`recgen.core.scenarios` (on the ground floor, beside the drive that holds them):
  frozen settings and scenarios, the built-in scenarios;
* :mod:`recgen.config.simulation`: the ``[simulation]`` section of the drive file
  (:func:`recgen.core.scenarios.settings_of` gives a run its settings);
* :mod:`~recgen.simulate.plant`: exact ZOH matrices of the drivetrain per backlash regime;
* :mod:`~recgen.simulate.runner`: one run's inputs (gains, profiles, noise) and
  :func:`run_scenario`, the Python API;
* :mod:`~recgen.simulate.loop`: the loop in Python (the reference);
* :mod:`~recgen.simulate.kernel`: the same loop in C, compiled with the generated filter;
* :mod:`~recgen.simulate.ideal`: the continuous linear model ``recgen design`` vets;
* :mod:`~recgen.simulate.metrics`, :mod:`~recgen.simulate.outputs`: numbers and files.

Python API (stable)::

    from recgen.simulate import run_scenario, SimSettings, Scenario
    traces = run_scenario(drive, "load_step", compensation="rec", variant="q31",
                          settings=SimSettings(tach="pulse", adc_bits=12),
                          injection=prbs)          # one sample per plant step
    traces.columns["shaft_torque_pu"]

See :func:`recgen.simulate.runner.run_scenario` for every argument. The
names below are imported on first use, so that loading the drive-file schema
(which includes ``[simulation]``) stays cheap.
"""

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the lazy names below, for the type checker
    from recgen.core.scenarios import BUILTIN_SCENARIOS, Ripple, Scenario, SimSettings
    from recgen.simulate.loop import EXTRA_COLUMNS, TRACE_COLUMNS, Traces
    from recgen.simulate.runner import design_filters, run_scenario

__all__ = [
    "run_scenario",
    "design_filters",
    "Traces",
    "TRACE_COLUMNS",
    "EXTRA_COLUMNS",
    "SimSettings",
    "Scenario",
    "Ripple",
    "BUILTIN_SCENARIOS",
]

_WHERE = {
    "run_scenario": "runner",
    "design_filters": "runner",
    "Traces": "loop",
    "TRACE_COLUMNS": "loop",
    "EXTRA_COLUMNS": "loop",
    "SimSettings": "recgen.core.scenarios",
    "Scenario": "recgen.core.scenarios",
    "Ripple": "recgen.core.scenarios",
    "BUILTIN_SCENARIOS": "recgen.core.scenarios",
}


def __getattr__(name: str) -> object:
    if name in _WHERE:
        where = _WHERE[name]
        module = where if where.startswith("recgen.") else f"recgen.simulate.{where}"
        return getattr(importlib.import_module(module), name)
    raise AttributeError(f"module 'recgen.simulate' has no attribute {name!r}")
