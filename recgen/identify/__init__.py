"""System identification: from a measured drive trace to the drive file (thesis ch. 5).

The pipeline, one module per arrow:

* :mod:`~recgen.identify.prbs`: the excitation (maximum-length PRBS, C table and injector);
* :mod:`~recgen.identify.traces`: read the measured CSV and refuse bad data;
* :mod:`~recgen.identify.frf`: ETFE over PRBS periods (or Welch), coherence, confidence
  bands, open loop from closed-loop data;
* :mod:`~recgen.identify.fit`: two-inertia + torque regulator + delay, weighted
  frequency-domain least squares, delay by sec. 5.1.3 and jointly; every further
  mode the residuals show, and the chain of inertias that has them;
* :mod:`~recgen.identify.adequacy`: whether the data support the fit (chi-square,
  whiteness, error bars, correlation, the log in step with the drive), and what to
  record again when they do not;
* :mod:`~recgen.identify.report`, :mod:`~recgen.identify.plots`: the JSON report,
  the drive TOML ``recgen build`` reads, and the plot.
"""

from recgen.identify.fit import Fit, Identification, identify, model_response
from recgen.identify.frf import Frf, estimate_frf, find_period
from recgen.identify.prbs import PrbsSpec, lfsr_bits, prbs_files, prbs_sequence
from recgen.identify.traces import Trace, read_trace

__all__ = [
    "PrbsSpec",
    "lfsr_bits",
    "prbs_sequence",
    "prbs_files",
    "Trace",
    "read_trace",
    "Frf",
    "estimate_frf",
    "find_period",
    "Fit",
    "Identification",
    "identify",
    "model_response",
]
