"""The references a compiled filter is judged against, rebuilt from its manifest entry.

Two references, kept apart on purpose:

- the **float64 design**: the discrete zpk (bilinear transform of the
  continuous design, before any quantisation), simulated with
  ``scipy.signal.sosfilt`` and evaluated as ``H(e^{jwT})`` in zpk form; it
  shares no code with the generator's section pairing or scaling;
- the **integer model**: :func:`recgen.fixedpoint.simulate` on the
  Implementation stored in the manifest, which the C must match bit for bit,
  plus its static bound analysis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from scipy import signal

from recgen.core.filters import CarriesIO, FilterIO
from recgen.core.formats import is_fixed
from recgen.manifest import ManifestFilter, read_filter
from recgen.verify import model
from recgen.verify.checks import rounding_bound_lsb, settle_samples

if TYPE_CHECKING:
    from collections.abc import Mapping

    from recgen.fixedpoint.formats import Implementation

__all__ = ["Reference"]


@dataclass
class Reference(CarriesIO):
    """One filter's references, per unit in and out, at the manifest entry's ``io``."""

    name: str
    variant: str
    io: FilterIO
    zeros: NDArray[np.complex128]
    poles: NDArray[np.complex128]
    gain: float
    implementation: Implementation | None = None

    @classmethod
    def from_manifest(cls, entry: ManifestFilter | Mapping[str, Any], variant: str) -> Reference:
        """Rebuild from a manifest filter: a :class:`recgen.manifest.ManifestFilter`.

        A raw ``filters[]`` dict is read through :func:`recgen.manifest.read_filter`
        first, so the manifest's keys are known to one module only.
        """
        mf = entry if isinstance(entry, ManifestFilter) else read_filter(entry)
        return cls(
            name=mf.name,
            variant=variant,
            io=mf.io,
            zeros=mf.zeros,
            poles=mf.poles,
            gain=mf.gain,
            implementation=mf.implementation,
        )

    # -- float64 design -------------------------------------------------------
    @cached_property
    def sos(self) -> NDArray[np.float64]:
        """Second-order sections of the discrete design (scipy's own pairing)."""
        return np.asarray(signal.zpk2sos(self.zeros, self.poles, self.gain), dtype=float)

    @property
    def output_limit(self) -> float:
        """Largest output magnitude the variant can deliver (clamp and/or full scale)."""
        lim = self.output_full_scale if is_fixed(self.variant) else math.inf
        if self.output_clamp is not None:
            lim = min(lim, self.output_clamp)
        return lim if math.isfinite(lim) else self.output_full_scale

    @property
    def implemented_clamp(self) -> float:
        """The clamp as the C applies it (pu): ``clamp_word`` in output words.

        Fixed point clamps at ``floor(clamp / OFS * 2^(W-1))`` words, just inside
        the configured clamp, f32 at the nearest float; comparing against the
        exact configured value would count every clamped sample as an error.
        Without a clamp: infinity.
        """
        impl = self.implementation
        word = None if impl is None else impl.clamp_word
        if impl is None or word is None:
            return math.inf if self.output_clamp is None else float(self.output_clamp)
        if is_fixed(self.variant):
            return float(word) / float(impl.output_scale)
        return float(word)

    @property
    def max_pole_radius(self) -> float:
        return float(np.max(np.abs(self.poles))) if self.poles.size else 0.0

    @property
    def dc_gain(self) -> float:
        """H(z = 1) of the discrete design."""
        return float(self.discrete_response(np.array([0.0]))[0].real)

    def discrete_response(self, freqs_hz: NDArray[np.float64]) -> NDArray[np.complex128]:
        """``H(e^{jwT})`` in zpk form (no polynomial expansion)."""
        z = np.exp(2j * math.pi * np.asarray(freqs_hz, dtype=float) * self.sample_time)
        h = np.full(z.shape, self.gain, dtype=complex)
        for q in self.zeros:
            h *= z - q
        for q in self.poles:
            h /= z - q
        return h

    def design_output(self, x_pu: NDArray[np.float64], fixed: bool) -> NDArray[np.float64]:
        """float64 design response to ``x_pu``, with the output clamp (and saturation if fixed)."""
        y = np.asarray(signal.sosfilt(self.sos, np.asarray(x_pu, dtype=float)), dtype=float)
        lim = math.inf
        if self.output_clamp is not None:
            lim = self.implemented_clamp
        if fixed:
            lim = min(lim, self.output_full_scale)
        return np.clip(y, -lim, lim) if math.isfinite(lim) else y

    @cached_property
    def impulse_peak(self) -> float:
        """Peak |output| (pu) for a full-scale input impulse, before clamping."""
        n = min(settle_samples(self.max_pole_radius, 1e-6), 200_000)
        x = np.zeros(max(n, 16))
        x[0] = self.input_full_scale
        return float(np.max(np.abs(signal.sosfilt(self.sos, x))))

    # -- integer / float model of the emitted C ------------------------------
    def simulate(self, codes: np.ndarray) -> np.ndarray:
        """The model's output (C type units) for input ``codes`` from a zero state."""
        if self.implementation is None:
            raise ValueError(f"{self.name}: the manifest carries no implementation to simulate")
        return model.simulate(self.implementation, codes)

    def simulate_traced(self, codes: np.ndarray) -> tuple[np.ndarray, dict[str, int]]:
        """Model output and per-node peak |value| (fixed point)."""
        if self.implementation is None:
            raise ValueError(f"{self.name}: the manifest carries no implementation to simulate")
        return model.simulate_traced(self.implementation, codes)

    def rounding_bound_lsb(self) -> float | None:
        """Worst-case |C output - exact linear output| in output LSB (None for floats).

        See :func:`recgen.verify.checks.rounding_bound_lsb`: every rounding
        through its own path, exact for residue-feedback sections.
        """
        impl = self.implementation
        if impl is None or not impl.is_fixed:
            return None

        return rounding_bound_lsb(impl)

    def worst_case(self) -> NDArray[np.float64] | None:
        """Worst-case input sequence from the bound analysis, in full-scale units."""
        if self.implementation is None:
            return None
        return model.worst_case(self.implementation)

    def bounds(self) -> tuple[bool, dict[str, float], dict[str, int | float], float] | None:
        """(overflow proved, headroom per node, bound per node, min headroom); None w/o model."""
        if self.implementation is None:
            return None
        return model.bounds(self.implementation)
