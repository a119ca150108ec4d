"""What the simulator reads from a loaded drive's ``[simulation]`` section.

The section's models and its validation live with the rest of the drive
file's schema in :mod:`recgen.config.simulation` (re-exported here);
:func:`settings_of` gives a run its settings.
"""

from __future__ import annotations

from recgen.config.simulation import (
    RippleEntry,
    ScenarioEntry,
    SimulationSection,
    parse_simulation,
)
from recgen.scenarios import SimSettings

__all__ = ["SimulationSection", "ScenarioEntry", "RippleEntry", "parse_simulation", "settings_of"]


def settings_of(drive) -> SimSettings:
    """The drive's ``[simulation]`` settings, or the defaults when the file has none."""
    sim = getattr(drive, "simulation", None)
    return sim if sim is not None else SimSettings()
