"""Fixed point: number formats, exact integer reference model, overflow bounds.

Public API::

    implement(cascade, variant, ...) -> Implementation   (realise; formats holds the type)
    simulate(impl, x) -> y, steady_state(impl, x0)       (reference)
    analyse_bounds(impl) -> BoundsReport                 (bounds)
    quantisation_report(impl, df) -> QuantisationReport  (quantize)
"""

from recgen.fixedpoint.bounds import BoundsReport, NodeBound, analyse_bounds
from recgen.fixedpoint.formats import SECTION_WORDS, Implementation, SectionImpl
from recgen.fixedpoint.quantize import QuantisationReport, check_quantised, quantisation_report
from recgen.fixedpoint.realise import implement
from recgen.fixedpoint.reference import simulate, steady_state, zero_state

__all__ = [
    "BoundsReport",
    "NodeBound",
    "analyse_bounds",
    "simulate",
    "steady_state",
    "zero_state",
    "SECTION_WORDS",
    "Implementation",
    "SectionImpl",
    "implement",
    "QuantisationReport",
    "check_quantised",
    "quantisation_report",
]
