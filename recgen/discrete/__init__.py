"""Discrete time: bilinear transform in zpk and second-order sections for fixed point."""

from recgen.discrete.bilinear import (
    DiscreteFilter,
    FrequencyDifference,
    ct_dt_difference,
    discretize,
)
from recgen.discrete.sos import NORMS, Section, SosCascade, norm_of, to_sos

__all__ = [
    "DiscreteFilter",
    "FrequencyDifference",
    "ct_dt_difference",
    "discretize",
    "NORMS",
    "Section",
    "SosCascade",
    "norm_of",
    "to_sos",
]
