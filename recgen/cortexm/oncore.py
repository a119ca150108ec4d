"""The filters of a generated folder on a Cortex-M core: bit-exact against the spec, and their cost.

``recgen verify DIR --core CORE`` and ``recgen build --core CORE``. Each
filter's C *as written in the folder* is cross-compiled for the core (the
strict flags at ``-O2``, as the Cortex-M tables of benchmarks/results.md),
its ``_process`` runs over two block lengths and its ``_step`` once per
sample (:func:`recgen.cortexm.measure.run_recgen`), and every output word is
compared with the Python reference model of the manifest's Implementation,
the spec, not with another build. A filter whose variant the core does not
run (f64 on a single-precision FPU, floats on the M0+) is listed as skipped.
"""

from __future__ import annotations

import importlib.util
import shutil
import tempfile
from pathlib import Path

import numpy as np

from recgen.cortexm.cores import CORES
from recgen.cortexm.measure import BLOCKS, run_recgen, stimulus
from recgen.errors import InputError

__all__ = ["OPT", "require_tools", "run_on_cores"]

#: Optimisation level of the on-core build (the Cortex-M build's level in results.md).
OPT = "-O2"


def require_tools(cores: tuple[str, ...]) -> None:
    """InputError (exit 2) naming what to install when the emulated run cannot happen."""
    if not cores:
        return
    if shutil.which("arm-none-eabi-gcc") is None:
        raise InputError(
            f"--core {cores[0]} needs arm-none-eabi-gcc: install the Debian packages "
            "gcc-arm-none-eabi libnewlib-arm-none-eabi, or leave out --core"
        )
    if importlib.util.find_spec("unicorn") is None:
        raise InputError(
            f"--core {cores[0]} needs the unicorn emulator: pip install unicorn "
            "(recgen's test extra has it), or leave out --core"
        )


def _entry(core, vd, mf) -> dict:
    """One filter of one variant folder on one core."""
    from recgen.fixedpoint.reference import simulate

    variant = vd.record.variant
    base = {"core": core.name, "filter": mf.name, "variant": variant, "opt": OPT}
    if variant not in core.variants:
        why = "has no FPU" if not core.hard_float else "has a single-precision FPU only"
        return {**base, "skipped": f"not run: the {core.name} {why}"}
    impl = mf.implementation
    x = stimulus(impl, BLOCKS[1])
    with tempfile.TemporaryDirectory(prefix="recgen-core-") as tmp:
        cost, ys = run_recgen(vd.path / mf.source, mf.name, x, core, Path(tmp), OPT)
    ref = np.asarray(simulate(impl, x), dtype=x.dtype)
    n = BLOCKS[0]

    def same(a: np.ndarray, b: np.ndarray) -> bool:
        return np.array_equal(np.asarray(a, dtype=x.dtype).view(np.uint8), b.view(np.uint8))

    exact = same(ys["process"], ref) and same(ys["process_short"], ref[:n])
    exact = exact and same(ys["step"], ref[:n])
    return {
        **base,
        "bit_exact": bool(exact),
        "samples": int(BLOCKS[1]),
        "process_instructions_per_sample": float(cost.process.instructions),
        "process_cycles_per_sample": float(cost.process.cycles),
        "step_instructions_per_call": float(cost.step.instructions),
        "step_cycles_per_call": float(cost.step.cycles),
        "code_bytes": int(cost.text_bytes),
    }


def run_on_cores(path: str | Path, cores: tuple[str, ...]) -> list[dict]:
    """Every filter under ``path`` (a variant folder or its parent) on every core in ``cores``.

    Parameters
    ----------
    path : str or Path
        A folder written by ``recgen generate`` (or its parent), as for ``recgen verify``.
    cores : tuple of str
        Names in :data:`recgen.cortexm.cores.CORES`.

    Returns
    -------
    list of dict
        Per core, variant folder and filter: ``bit_exact`` (``_process`` over both
        blocks and ``_step`` give exactly the reference model's words), the
        emulated instructions and estimated cycles per sample inside a block and
        per ``_step`` call, and ``code_bytes``; or ``skipped`` with the reason.
    """
    from recgen.verify.run import find_variant_dirs

    require_tools(cores)
    dirs = find_variant_dirs(path)
    return [_entry(CORES[c], vd, mf) for c in cores for vd in dirs for mf in vd.record.filters]


def failures(entries: list[dict]) -> list[str]:
    """One sentence per filter that is not bit-exact on its core."""
    return [
        f"{e['filter']} [{e['variant']}] on the {e['core']} (emulated, arm-none-eabi-gcc "
        f"{e['opt']}): the output differs from the reference model"
        for e in entries
        if e.get("bit_exact") is False
    ]


__all__ += ["failures"]
