"""The coefficient sheet: what a field engineer needs to enter and check the filters.

:mod:`~recgen.sheet.campbell` (ripple run speeds), :mod:`~recgen.sheet.plots`
(deterministic inline SVG), :mod:`~recgen.sheet.coefficients` (drive-form
sections, coefficients.csv / .json), :mod:`~recgen.sheet.render` (Jinja).
"""

from recgen.sheet.campbell import HARMONICS, CampbellLine, CampbellRow, campbell_table
from recgen.sheet.coefficients import (
    CoefficientEntry,
    CoefficientTable,
    coefficients_csv,
    coefficients_json,
)
from recgen.sheet.render import render_sheet

__all__ = [
    "HARMONICS",
    "CampbellLine",
    "CampbellRow",
    "campbell_table",
    "CoefficientEntry",
    "CoefficientTable",
    "coefficients_csv",
    "coefficients_json",
    "render_sheet",
]
