"""The drive's one delay budget: what each analysis counts, and each term once.

``[torque_regulator] delay`` is the torque path outside the compensator
(regulator, modulator, anti-alias filter, sensor); the compensator adds its
own latency: a zero-order hold (half a sample on average) plus
``[rec] computation_delay`` between reading the sensor and writing the D/A
(thesis 5.4; domain brief "Delay budget"). Three delays follow from it:

* ``plant_delay_s`` = torque_regulator.delay + rec.computation_delay: the
  pure delay of the plant the sampled check (:mod:`recgen.design.sampled`)
  and the simulator close their loops through; the hold itself is modelled
  exactly there, so nothing is counted twice;
* ``loop_delay_s`` = plant_delay_s + rec.sample_time / 2: the delay the
  continuous-time analyses of the closed loops use (loop vetting, margins,
  robustness sweeps, root loci, the control chart). A continuous loop has
  one delay element, on the whole torque reference, so the hold's average
  latency sits there; it stands for the speed regulator's hold as well,
  exact when both run at the same rate (the bundled examples), and the
  sampled check is exact in every case;
* ``design_delay_s`` = rec.design_delay if given, else loop_delay_s: the
  delay of the REC's design model (the Pade plant of the LQR/LQE). The
  thesis over-estimates it on purpose (7.4 ms budgeted, designed for 8 ms);
  ``rec.design_delay`` does so without changing the vetted plant.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from recgen.core.drive import Drive, TorqueRegulator

__all__ = [
    "DelayTerm",
    "DelayBudget",
    "delay_budget",
    "plant_regulator",
    "loop_regulator",
    "design_regulator",
]


@dataclass(frozen=True)
class DelayTerm:
    """One latency in the torque path: what it is, how long, and the drive-file field."""

    name: str
    seconds: float
    source: str

    def to_dict(self) -> dict[str, Any]:
        """One entry of design.json's ``delay_budget.terms``."""
        return {"name": self.name, "seconds": self.seconds, "source": self.source}


@dataclass(frozen=True)
class DelayBudget:
    """The terms of the torque path's latency and the delay each analysis uses (s)."""

    terms: tuple[DelayTerm, ...]
    plant_delay_s: float  # torque_regulator.delay + rec.computation_delay (sampled check)
    hold_s: float  # rec.sample_time / 2: the hold's average latency (continuous analyses)
    design_delay_s: float  # the REC's design model
    design_delay_given: bool  # True when rec.design_delay set it

    @property
    def loop_delay_s(self) -> float:
        """Plant delay plus the hold's average latency: the continuous loops' one delay."""
        return self.plant_delay_s + self.hold_s

    @property
    def total_s(self) -> float:
        """The budget's total, every term once (= :attr:`loop_delay_s`)."""
        return self.loop_delay_s

    @property
    def design_margin_s(self) -> float:
        """How much the design over-estimates the budget (0 unless rec.design_delay is set)."""
        return self.design_delay_s - self.total_s

    @property
    def design_delay_source(self) -> str:
        """Where the design delay comes from, as the sheet names it."""
        return "rec.design_delay" if self.design_delay_given else "the budget's total"

    def to_dict(self) -> dict[str, Any]:
        """design.json's ``delay_budget``."""
        return {
            "terms": [t.to_dict() for t in self.terms],
            "plant_delay_s": self.plant_delay_s,
            "hold_s": self.hold_s,
            "loop_delay_s": self.loop_delay_s,
            "total_s": self.total_s,
            "design_delay_s": self.design_delay_s,
            "design_delay_source": self.design_delay_source,
            "sampled_check": "plant_delay_s, the hold modelled exactly",
            "continuous_vetting": "loop_delay_s",
        }


def delay_budget(drive: Drive) -> DelayBudget:
    """The delay budget of ``drive`` (see the module docstring for what counts where).

    Parameters
    ----------
    drive : Drive
        The validated drive: ``torque_regulator.delay``, ``rec.computation_delay``,
        ``rec.sample_time`` and ``rec.design_delay`` make the budget.

    Returns
    -------
    DelayBudget
        Its terms and the plant, continuous-loop and design delays (s).
    """
    tr = drive.torque_regulator
    rec = drive.rec
    hold = 0.5 * rec.sample_time
    terms = (
        DelayTerm(
            "torque path outside the REC (regulator, modulator, anti-alias, sensor)",
            tr.delay,
            "torque_regulator.delay",
        ),
        DelayTerm(
            "REC computation (sensor read to D/A write)",
            rec.computation_delay,
            "rec.computation_delay",
        ),
        DelayTerm("REC zero-order hold (half a sample on average)", hold, "rec.sample_time / 2"),
    )
    plant = tr.delay + rec.computation_delay
    given = rec.design_delay is not None
    design = plant + hold if rec.design_delay is None else float(rec.design_delay)
    return DelayBudget(
        terms=terms,
        plant_delay_s=plant,
        hold_s=hold,
        design_delay_s=design,
        design_delay_given=given,
    )


def _with_delay(drive: Drive, seconds: float) -> TorqueRegulator:
    return dataclasses.replace(drive.torque_regulator, delay=seconds)


def plant_regulator(drive: Drive) -> TorqueRegulator:
    """The torque regulator at the plant delay (sampled check, simulator)."""
    return _with_delay(drive, delay_budget(drive).plant_delay_s)


def loop_regulator(drive: Drive) -> TorqueRegulator:
    """The torque regulator at the continuous loops' delay (plant delay plus half a sample)."""
    return _with_delay(drive, delay_budget(drive).loop_delay_s)


def design_regulator(drive: Drive) -> TorqueRegulator:
    """The torque regulator of the REC's design model (at the design delay)."""
    return _with_delay(drive, delay_budget(drive).design_delay_s)
