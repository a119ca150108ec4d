"""Count the calls of the pipeline's expensive stages during one run (conftest's lab build).

:func:`counting` wraps each named function and replaces every module-global
binding of it (``from recgen.fixedpoint import implement`` included, in
modules imported before or during the run), so a call through any import
path is counted. Keys say what was worked on: the drive's identity for a
design, the sha256 of the filter's zpk JSON for a discretisation,
``role/variant`` for an implementation; a word optimisation is
filed under the implementation it ran in (``outside`` when in none), so a
test can tell "optimised once per implementation" from "optimised again".
"""

from __future__ import annotations

import contextlib
import importlib
import sys
from collections import Counter, defaultdict

__all__ = ["counting"]

_TARGETS = {
    "design_drive": ("recgen.design", "design_drive"),
    "design_rec": ("recgen.design.rec", "design_rec"),
    "design_notch": ("recgen.design.notch", "design_notch"),
    "discretize": ("recgen.discrete.bilinear", "discretize"),
    "implement": ("recgen.fixedpoint.realise", "implement"),
    "optimise_words": ("recgen.fixedpoint.wordopt", "optimise_words"),
    "optimise_float32_words": ("recgen.fixedpoint.wordopt", "optimise_float32_words"),
}


def _key(label: str, args: tuple, kwargs: dict, active: list[str]) -> str:
    if label in ("design_drive", "design_rec", "design_notch"):
        from recgen.core.drive import drive_sha256

        return drive_sha256(args[0] if args else kwargs["drive"])
    if label == "discretize":  # the filter's zpk as the manifest writes it ("continuous")
        import hashlib
        import json

        from recgen.manifest import zpk_to_json

        cf = args[0] if args else kwargs["cf"]
        zpk = json.dumps(zpk_to_json(cf.zeros, cf.poles, cf.gain), sort_keys=True)
        return hashlib.sha256(zpk.encode()).hexdigest()
    if label == "implement":
        cascade = args[0] if args else kwargs["cascade"]
        variant = args[1] if len(args) > 1 else kwargs["variant"]
        return f"{cascade.role}/{variant}"
    return active[-1] if active else "outside"


@contextlib.contextmanager
def counting():
    """``{label: {key: calls}}`` filled while the block runs; every binding restored after."""
    counts: dict[str, Counter] = defaultdict(Counter)
    active: list[str] = []  # the implementations running now (innermost last)
    patched = []
    wrappers: dict[int, object] = {}  # id(wrapper) -> the original it stands for
    for label, (module, attr) in _TARGETS.items():
        original = getattr(importlib.import_module(module), attr)

        def wrapper(*args, _fn=original, _label=label, **kwargs):
            key = _key(_label, args, kwargs, active)
            counts[_label][key] += 1
            if _label != "implement":
                return _fn(*args, **kwargs)
            active.append(key)
            try:
                return _fn(*args, **kwargs)
            finally:
                active.pop()

        wrappers[id(wrapper)] = original
        for mod in list(sys.modules.values()):
            namespace = getattr(mod, "__dict__", None)
            if not namespace or not getattr(mod, "__name__", "").startswith("recgen"):
                continue
            for name, value in list(namespace.items()):
                if value is original:
                    patched.append((mod, name, original))
                    setattr(mod, name, wrapper)
    try:
        yield counts
    finally:
        for mod, name, original in reversed(patched):
            setattr(mod, name, original)
        # modules imported during the block bound the wrapper: point them back too
        for mod in list(sys.modules.values()):
            namespace = getattr(mod, "__dict__", None)
            if not namespace or not getattr(mod, "__name__", "").startswith("recgen"):
                continue
            for name, value in list(namespace.items()):
                if id(value) in wrappers:
                    setattr(mod, name, wrappers[id(value)])
