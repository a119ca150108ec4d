"""The notch or REC as the loop steps it: the Python reference model of the generated C.

:class:`ReferenceFilter` runs :func:`recgen.fixedpoint.simulate` (bit for bit
what ``<prefix>_step`` returns) one sample at a time, converting per unit to
the variant's words and back as the C interface does (round half to even,
saturate).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from recgen.fixedpoint import simulate, steady_state

if TYPE_CHECKING:
    from recgen.fixedpoint.formats import Implementation

__all__ = ["ReferenceFilter"]


class ReferenceFilter:
    """``step(x_pu) -> y_pu`` of one Implementation, state kept between calls."""

    def __init__(self, impl: Implementation, steady_input: float = 0.0) -> None:
        self.impl = impl
        word = impl.to_word(np.array([steady_input]))
        self.state = steady_state(impl, word)
        # the steady output: one more sample of the same input (a fixed point of the recursion)
        probe = self.state.copy()
        self.steady_output = float(impl.from_word(simulate(impl, word, state=probe))[0])

    def step(self, x_pu: float) -> float:
        """One sample: per unit in, per unit out."""
        word = self.impl.to_word(np.array([x_pu]))
        return float(self.impl.from_word(simulate(self.impl, word, state=self.state))[0])
