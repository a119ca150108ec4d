"""Drivetrain models as python-control state-space objects, one module per model."""

from recgen.models.pade import pade_coefficients, pade_delay
from recgen.models.plant import RecDesignPlant, cascade, drive_plant, rec_design_plant
from recgen.models.speed_regulator import SpeedGains, feedforward, outer_regulator, speed_gains
from recgen.models.torque_regulator import regulator_lag, torque_lag, torque_path
from recgen.models.twoinertia import two_inertia_full, two_inertia_rec_form

__all__ = [
    "pade_coefficients",
    "pade_delay",
    "RecDesignPlant",
    "cascade",
    "drive_plant",
    "rec_design_plant",
    "SpeedGains",
    "feedforward",
    "outer_regulator",
    "speed_gains",
    "torque_lag",
    "regulator_lag",
    "torque_path",
    "two_inertia_full",
    "two_inertia_rec_form",
]
