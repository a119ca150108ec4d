"""The filters of a generated folder on a Cortex-M core: bit-exact against the spec, and their cost.

``recgen verify DIR --core CORE`` and ``recgen build --core CORE``. Each
filter's C *as written in the folder* is cross-compiled for the core (the
strict flags at ``-O2``, as the Cortex-M tables of benchmarks/results.md),
its ``_process`` runs over two block lengths of the measurement's headline
input (white noise in the output's linear range, :data:`recgen.cortexm.measure.INPUTS`)
and its ``_step`` once per sample (:func:`recgen.cortexm.measure.run_recgen`, which counts the
instructions), then ``_process`` over the worst-case input of every node the
bound analysis names (full-scale sign sequences that drive the section
outputs and the output stage to their peaks, so saturation and clamp run too);
every output word is compared with the Python reference model of the
manifest's Implementation, the spec, not with another build. A filter whose
variant the core does not run (f64 on a single-precision FPU, floats on the
M0+) is listed as skipped; one whose C does not cross-compile fails.
"""

from __future__ import annotations

import importlib.util
import shutil
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from recgen.core.errors import InputError
from recgen.cortexm.cores import CORES, Core
from recgen.cortexm.measure import BLOCKS, outputs_match, run_recgen, stimulus
from recgen.fixedpoint.bounds import analyse_bounds
from recgen.fixedpoint.reference import simulate
from recgen.verify.build import compiler_version
from recgen.verify.run import find_variant_dirs

if TYPE_CHECKING:
    from recgen.fixedpoint.formats import Implementation
    from recgen.manifest import ManifestFilter
    from recgen.verify.run import VariantDir

__all__ = ["OPT", "failures", "require_tools", "run_on_cores"]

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


def _worst_cases(impl: Implementation) -> dict[str, np.ndarray]:
    """{node: full-scale input words that drive it to its peak}, one block each."""
    rep = analyse_bounds(impl)
    nodes = [n.name for n in rep.nodes if n.name == "out" or n.name.endswith(".y")]
    return {f"worst:{n}": rep.worst_case_words(n, BLOCKS[1]) for n in nodes}


def _first_error(exc: Exception) -> str:
    """The compiler's first error line (or the exception's first line), for one sentence."""
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    line = next((ln for ln in lines if "error" in ln.lower() and " failed:" not in ln), None)
    return (line or (lines[0] if lines else type(exc).__name__))[:300]


def _entry(core: Core, vd: VariantDir, mf: ManifestFilter, compiler: str) -> dict[str, Any]:
    """One filter of one variant folder on one core."""
    variant = vd.record.variant
    base = {"core": core.name, "filter": mf.name, "variant": variant, "opt": OPT}
    if variant not in core.variants:
        why = "has no FPU" if not core.hard_float else "has a single-precision FPU only"
        return {**base, "skipped": f"not run: the {core.name} {why}"}
    impl = mf.implementation
    if impl is None:  # a CMSIS-DSP folder's filter: its kernel is CMSIS's, not recgen's C
        return {**base, "skipped": "not run: the manifest holds no recgen implementation"}
    x = stimulus(impl, BLOCKS[1])
    extra = _worst_cases(impl)
    from unicorn.unicorn import UcError

    with tempfile.TemporaryDirectory(prefix="recgen-core-") as tmp:
        try:
            cost, ys = run_recgen(vd.path / mf.source, mf.name, x, core, Path(tmp), OPT, extra)
        except (RuntimeError, OSError, UcError) as exc:  # the C did not build or run: a verdict
            return {**base, "compiler": compiler, "bit_exact": False, "error": _first_error(exc)}
    exact = outputs_match(ys, np.asarray(simulate(impl, x), dtype=x.dtype))
    for name, xe in extra.items():
        ref = np.asarray(simulate(impl, xe), dtype=xe.dtype)
        exact = exact and np.array_equal(ys[name].view(np.uint8), ref.view(np.uint8))
    return {
        **base,
        "compiler": compiler,
        "bit_exact": bool(exact),
        "samples": int(BLOCKS[1]),
        "worst_case_inputs": len(extra),
        "process_instructions_per_sample": float(cost.process.instructions),
        "process_cycles_per_sample": float(cost.process.cycles),
        "step_instructions_per_call": float(cost.step.instructions),
        "step_cycles_per_call": float(cost.step.cycles),
        "code_bytes": int(cost.text_bytes),
    }


def run_on_cores(path: str | Path, cores: tuple[str, ...]) -> list[dict[str, Any]]:
    """Every filter under ``path`` (a variant folder or its parent) on every core in ``cores``.

    Parameters
    ----------
    path : str or Path
        A folder written by ``recgen generate`` (or its parent), as for ``recgen verify``.
    cores : tuple of str
        Names in :data:`recgen.cortexm.cores.CORES`; the tools are checked by the
        caller (:func:`require_tools`).

    Returns
    -------
    list of dict
        Per core, variant folder and filter: ``bit_exact`` (every output word of
        ``_process`` and ``_step`` equals the reference model's), the compiler,
        the emulated instructions and estimated cycles per sample inside a block
        and per ``_step`` call, and ``code_bytes``; ``error`` when the C did not
        cross-compile or run; or ``skipped`` with the reason.
    """
    dirs = find_variant_dirs(path)
    compiler = compiler_version("arm-none-eabi-gcc")
    return [
        _entry(CORES[c], vd, mf, compiler) for c in cores for vd in dirs for mf in vd.record.filters
    ]


def failures(entries: list[dict[str, Any]]) -> list[str]:
    """One sentence per filter that is not bit-exact on its core (or did not build there)."""
    out = []
    for e in entries:
        if e.get("bit_exact") is not False:
            continue
        where = f"{e['filter']} [{e['variant']}] on the {e['core']} (emulated, {e['opt']})"
        if "error" in e:
            out.append(f"{where}: did not cross-compile or run: {e['error']}")
        else:
            out.append(f"{where}: the output differs from the reference model")
    return out
