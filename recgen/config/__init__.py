"""Read a drive's TOML file, validate it, and convert it once to per unit.

A drive file has the sections ``[drive]``, ``[mechanics]``,
``[torque_regulator]``, ``[speed_regulator]`` and, optionally, ``[rec]`` and
``[notch]``. Quantities are strings with units (see :mod:`recgen.core.units`);
per-unit and dimensionless values are plain numbers. Every problem found is
reported at once, one line each, as ``<file>: [section] key: what was
expected``, in one :class:`recgen.core.errors.InputError` (exit status 2).

``[mechanics]`` takes one of four forms, told apart by its keys:

* physical two-inertia: ``motor_inertia``, ``load_inertia`` (``"lbf*in*s^2"``,
  ``"kg*m^2"``, or WK^2 ``"lb*ft^2"``), ``stiffness`` (torque per radian),
  optional ``damping`` (torque per rad/s) or ``damping_ratio``; needs
  ``[drive] torque_base`` and ``speed_base``;
* per unit: ``motor_inertia_pu``, ``load_inertia_pu`` (seconds: a number or
  ``"0.21 s"``), ``stiffness_pu`` (1/s), optional ``damping_pu`` or
  ``damping_ratio``; bases optional;
* statistics, as a site measures them: ``resonance``, ``antiresonance``
  (rates), ``inertia`` (total, per-unit seconds), optional ``damping_ratio``;
  bases optional;
* multi-mass: ``[[mechanics.inertia]]`` tables (``name``, ``inertia`` or
  ``inertia_pu``, ``gear_ratio`` = motor speed / this inertia's speed,
  ``load_share``) and ``[[mechanics.spring]]`` tables (``between = ["a",
  "b"]``, ``stiffness`` or ``stiffness_pu``, optional ``damping`` or
  ``damping_pu``, ``sensor = true`` on the one shaft with the torque sensor,
  ``gear_ratio`` when the spring joins shafts at different speeds), a chain or
  a tree, plus an optional ``mode`` (which motor-visible mode the equivalent
  two-inertia model matches, 1 = first). The first inertia is the motor.
  Each shaft is put in per unit on its own bases (``w_b/GR``, ``T_b GR``),
  i.e. reflected to the motor by ``1/GR^2``; ``Drive.mechanics`` is then the
  equivalent two-inertia model of :func:`recgen.models.multimass.equivalent_two_inertia`.

Assumed when absent: ``[rec]`` takes the :class:`recgen.core.drive.RecSpec`
defaults; a missing ``[notch]`` is ``preset = "hard"``; a preset notch sits at
0.975 x the resonance (under-estimate, as the thesis advises: 285 rad/s
against the lab's 292) unless ``frequency`` is given.

Layout, in the order a file goes through it:

* :mod:`~recgen.config.loader`: bytes -> TOML -> sections -> :class:`~recgen.core.drive.Drive`
  (:func:`load_config`, :func:`parse_config`);
* :mod:`~recgen.config.fields`: field types (quantities with units, numbers, C names);
* :mod:`~recgen.config.sections`: the schema, one pydantic model per section and form;
* :mod:`~recgen.config.simulation`: the ``[simulation]`` section;
* :mod:`~recgen.config.problems`: problem collection (one line each, "did you mean");
* :mod:`~recgen.config.mechanics`, :mod:`~recgen.config.convert`: conversion to per unit.
"""

from __future__ import annotations

from recgen.config.loader import MAX_CONFIG_BYTES, MAX_LINE_LENGTH, load_config, parse_config
from recgen.config.mechanics import mechanics_form
from recgen.config.sections import (
    MAX_DELAY_S,
    MAX_SAMPLE_TIME_S,
    MECHANICS_FORMS,
    REQUIRED_SECTIONS,
    SECTION_MODELS,
    SECTIONS,
    DriveSection,
    InertiaEntry,
    MultiMassMechanics,
    NotchSection,
    PerUnitMechanics,
    PhysicalMechanics,
    RecSection,
    SpeedRegulatorSection,
    SpringEntry,
    StatisticsMechanics,
    TorqueRegulatorSection,
)

__all__ = [
    "load_config",
    "parse_config",
    "SECTIONS",
    "MAX_DELAY_S",
    "MAX_SAMPLE_TIME_S",
    "MAX_CONFIG_BYTES",
    "MAX_LINE_LENGTH",
    "SECTION_MODELS",
    "MECHANICS_FORMS",
    "mechanics_form",
    "REQUIRED_SECTIONS",
    "DriveSection",
    "PhysicalMechanics",
    "PerUnitMechanics",
    "StatisticsMechanics",
    "InertiaEntry",
    "SpringEntry",
    "MultiMassMechanics",
    "TorqueRegulatorSection",
    "SpeedRegulatorSection",
    "RecSection",
    "NotchSection",
]
