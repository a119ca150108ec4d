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

The Python API (docs/api.md): ``recgen.load``, ``recgen.build`` (:mod:`recgen.api`)
and ``recgen.export.matlab`` (:mod:`recgen.export`), imported on first use so that
``import recgen`` and the command line stay light.
"""

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # what the lazy names below resolve to, for the type checker
    from recgen import export
    from recgen.api import build, load

__version__ = "0.1.0"

__all__ = ["__version__", "load", "build", "export"]

#: attribute -> (module, name or None for the module itself)
_LAZY = {"load": ("recgen.api", "load"), "build": ("recgen.api", "build"),
         "export": ("recgen.export", None)}  # fmt: skip


def __getattr__(name: str) -> object:
    if name not in _LAZY:
        raise AttributeError(f"module 'recgen' has no attribute {name!r}")
    module, attr = _LAZY[name]
    mod = importlib.import_module(module)
    return mod if attr is None else getattr(mod, attr)


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])
