"""recgen: resonance compensators and notch filters for AC drives, emitted as verified C.

The pipeline, one package or module per arrow::

    config (TOML with units) -> drive (frozen per-unit description)
      -> models (plant, speed regulators, multi-mass)
      -> design (REC by LQR/LTR, notch, loop vetting, robustness)
      -> discrete (bilinear transform, second-order sections)
      -> fixedpoint (number formats, integer reference, overflow bounds)
      -> codegen (Jinja templates + C runtime)
      -> verify (cffi build, bit-exact and frequency-response checks)
      -> sheet (coefficient sheet for the field engineer)
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
