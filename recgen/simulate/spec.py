"""The simulation's settings and scenarios: re-exported from :mod:`recgen.scenarios`.

They sit on the ground floor with :class:`recgen.drive.Drive` (the drive-file
reader fills them, the simulator runs them); this name stays for the
simulator's modules.
"""

from recgen.scenarios import (
    BUILTIN_SCENARIOS,
    COMPENSATIONS,
    DEFAULT_RIPPLE,
    MAX_DURATION_S,
    Ripple,
    Scenario,
    SimSettings,
    scenario_by_name,
)

__all__ = [
    "MAX_DURATION_S",
    "Ripple",
    "SimSettings",
    "Scenario",
    "BUILTIN_SCENARIOS",
    "COMPENSATIONS",
    "DEFAULT_RIPPLE",
    "scenario_by_name",
]
