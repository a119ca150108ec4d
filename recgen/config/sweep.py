"""The drive file's optional ``[sweep]`` section: the time-domain Monte Carlo (``recgen sweep``).

Validated like every other section; :func:`parse_sweep` is the hook
:func:`recgen.config.parse_config` calls and gives the frozen
:class:`recgen.core.scenarios.SweepSettings` the sweep reads.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Literal

from pydantic import Field, StrictInt, StrictStr

from recgen.config.fields import N, _Section
from recgen.core.scenarios import (
    SWEEP_DISTRIBUTIONS,
    SWEEP_QUANTITIES,
    SweepQuantity,
    SweepSettings,
)

__all__ = ["SweepSection", "SweepParameterEntry", "parse_sweep", "MAX_SWEEP_DRAWS"]

#: Most draws one sweep may ask for (10^6 draws of a 2 s run are days on one core).
MAX_SWEEP_DRAWS = 1_000_000

if TYPE_CHECKING:
    from recgen.config.problems import _Problems  # problems reads the sections, this among them

    # a Literal built from a tuple is no static type: the checker reads the names as str
    _QuantityName = str
    _DistributionName = str
else:  # one list each: recgen.core.scenarios
    _QuantityName = Literal[SWEEP_QUANTITIES]
    _DistributionName = Literal[SWEEP_DISTRIBUTIONS]


class SweepParameterEntry(_Section):
    """One ``[[sweep.parameter]]`` table: a quantity's distribution and relative spread."""

    name: _QuantityName
    distribution: _DistributionName | None = None
    spread: Annotated[
        float | None,
        *N("relative sigma (normal, lognormal) or half-width (uniform), e.g. 0.1", ge=0.0, le=1.0),
    ]


class SweepSection(_Section):
    """The ``[sweep]`` section."""

    draws: Annotated[StrictInt | None, Field(default=None, ge=1, le=MAX_SWEEP_DRAWS)]
    seed: Annotated[StrictInt | None, Field(default=None, ge=0)]
    build_draws: Annotated[StrictInt | None, Field(default=None, ge=0, le=10000)]
    variance: Annotated[
        float | None,
        *N("relative variance of the chart's five parameters, e.g. 0.01", gt=0.0, le=0.25),
    ]
    torque_rating: Annotated[
        float | None, *N("per-unit shaft torque rating, e.g. 1.5", gt=0.0, le=100.0)
    ]
    scenario: Annotated[
        StrictStr | None, Field(default=None, pattern=r"^[A-Za-z_][A-Za-z0-9_]{0,39}$")
    ]
    parameter: list[SweepParameterEntry] | None = None


def parse_sweep(problems: _Problems, sec: SweepSection) -> SweepSettings:
    """Settings from the validated ``[sweep]`` section; a quantity named twice is a problem."""
    values = {
        k: getattr(sec, k)
        for k in ("draws", "seed", "build_draws", "variance", "torque_rating", "scenario")
        if getattr(sec, k) is not None
    }
    quantities = []
    seen: set[str] = set()
    for i, entry in enumerate(sec.parameter or ()):
        if entry.name in seen:
            problems.add(
                f"[sweep] parameter[{i + 1}].name",
                "is drawn by an earlier [[sweep.parameter]]: give each quantity once",
                entry.name,
            )
        seen.add(entry.name)
        distribution = entry.distribution
        # no spread given: the chart's sigma, sqrt(variance)
        spread = (
            entry.spread
            if entry.spread is not None
            else values.get("variance", SweepSettings.variance) ** 0.5
        )
        quantities.append(
            SweepQuantity(
                entry.name,
                distribution if distribution is not None else SweepQuantity.distribution,
                spread,
            )
        )
    return SweepSettings(**values, quantities=tuple(quantities))
