"""The loop in C: ``kernel.c`` compiled once per (filter, variant) with the generated filter.

The kernel is the hand-written C twin of :func:`recgen.simulate.loop.run_python`;
the generated ``<drive>_<role>.c`` of the chosen variant (from
:func:`recgen.pipeline.emit_variant`, exactly what ``recgen generate`` writes)
is compiled beside it with the strict flags of :mod:`recgen.verify.build`
and its ``_step`` is called directly from the loop at its sample time. The
linear parts come in as the exact ZOH matrices of :mod:`recgen.simulate.plant`;
nonlinearities (clamps, rate limit, backlash regime, tach floor, A/D) are
applied per step in C. ``templates/fmu_drive_core.c.j2`` is the same loop in
step form (the drive FMU, :mod:`recgen.simulate.fmu`): change both together;
tests/toplevel/test_fmu.py holds the FMU's load step equal to this kernel's trace.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from cffi import FFI
from numpy.typing import NDArray

from recgen.core.errors import DesignError, InputError
from recgen.core.formats import format_of
from recgen.io import swap
from recgen.pipeline import emit_variant
from recgen.simulate.filters import ReferenceFilter
from recgen.simulate.loop import EXTRA_COLUMNS, RUNAWAY_PU, TRACE_COLUMNS, LoopInputs, Traces
from recgen.verify.build import BuildError, FilterApi, compile_filters, find_compiler

if TYPE_CHECKING:
    from recgen.fixedpoint.formats import Implementation
    from recgen.simulate.plant import PlantModel
    from recgen.simulate.runner import DesignedFilters

#: cffi ships no types: its FFI and the library it opens are dynamic objects.
_Kernel = tuple[Any, Any]

__all__ = ["run_c", "KernelRun", "kernel_source", "kernel_parameters"]

_CDEF = """
int64_t recgen_sim_run(const double *dp, const int64_t *ip, const double *mats, const double *gaps,
                       const double *ripple, const double *x0, const double *speed_ref,
                       const double *load_in, const double *inj, const double *noise,
                       const uint8_t *drop, double *vbuf, double *out, double *fail,
                       double *ds, int64_t *is, unsigned char *fs);
size_t recgen_sim_filter_bytes(void);
"""
_KERNEL_NAME = "recgen_sim_kernel.c"
_CACHE: dict[tuple[str | None, str | None, str | None], _Kernel] = {}
_TMP: list[tempfile.TemporaryDirectory[str]] = []
_TACH = {"ideal": 0, "simple": 1, "pulse": 2}
_COMP = {"off": 0, "notch": 1, "rec": 2}
#: Doubles and integers of the state a run carries between chunks (kernel.c's SIM_DSTATE, Q_*).
_DSTATE = 64 + 16 + 16
_ISTATE = 5
_Q_K0, _Q_FIRST_TICK = 4, 3


def kernel_source(prefix: str | None, variant: str) -> str:
    """``kernel.c`` with its configuration macros for filter ``prefix`` (None: no filter)."""
    body = (Path(__file__).with_name("kernel.c")).read_text(encoding="utf-8")
    head = ["/* generated configuration of the simulation kernel */"]
    if prefix is None:
        head += ["#define SIM_HAS_FILTER 0", "#define SIM_FIXED 0"]
    else:
        fmt = format_of(variant)
        lo, hi = (float(w) for w in fmt.word_range) if fmt.is_fixed else (0.0, 0.0)
        head += [
            "#define SIM_HAS_FILTER 1",
            f'#define SIM_FILTER_HEADER "{prefix}.h"',
            f"#define SIM_FILTER_T {fmt.c_type}",
            f"#define SIM_FILTER_STATE {prefix}_state_t",
            f"#define SIM_FILTER_STEP {prefix}_step",
            f"#define SIM_FILTER_INIT_STEADY {prefix}_init_steady",
            f"#define SIM_FIXED {1 if fmt.is_fixed else 0}",
            f"#define SIM_WORD_MIN ({lo!r})",
            f"#define SIM_WORD_MAX ({hi!r})",
        ]
    return "\n".join(head) + "\n" + body


def _compiled(designed: DesignedFilters | None, role: str | None, variant: str) -> _Kernel:
    """(ffi, lib) of the kernel with ``role``'s filter in ``variant`` (cached per process)."""

    if role is not None and designed is None:
        raise ValueError(f"a run with the {role} in the loop needs its designed filters")
    sha = None if designed is None or role is None else designed.stages.design_sha256
    key = (sha, role, variant if role else None)
    if key in _CACHE:
        return _CACHE[key]
    cc = "gcc" if find_compiler("gcc") else ("clang" if find_compiler("clang") else None)
    if cc is None:
        raise InputError(
            "no C compiler found (gcc or clang on PATH): recgen simulate compiles the generated "
            "C into the loop; install one (Debian: apt-get install gcc)"
        )
    scratch = Path(tempfile.gettempdir())
    swap.sweep_scratch(scratch, "sim")  # the kernels of killed runs (recgen-sim-<pid>-*)
    with swap.scratch_errors(scratch, "the simulation kernel"):
        tmp = tempfile.TemporaryDirectory(prefix=swap.scratch_prefix("sim"))
        _TMP.append(tmp)
        src = Path(tmp.name) / "src"
        src.mkdir()
        apis = []
        prefix = None
        if role is not None and designed is not None:
            files = emit_variant(designed.stages, variant)
            for name, text in files.items():
                (src / name).write_text(text, encoding="utf-8")
            prefix = designed.filter_stage(role).prefix
            apis = [FilterApi(prefix, variant, f"{prefix}.h", f"{prefix}.c")]
        (src / _KERNEL_NAME).write_text(kernel_source(prefix, variant), encoding="utf-8")
    try:
        build = compile_filters(
            src, apis, Path(tmp.name) / "build", compiler=cc, extra_sources=(_KERNEL_NAME,)
        )
    except BuildError as exc:  # pragma: no cover - the kernel is tested warning-free
        raise DesignError(f"the simulation kernel did not compile: {exc}") from None
    ffi = FFI()
    ffi.cdef(_CDEF)
    lib = ffi.dlopen(str(build.library))
    _CACHE[key] = (ffi, lib)
    return ffi, lib


def _matrices(plant: PlantModel) -> NDArray[np.float64]:
    """Every regime's matrices, flat, in the kernel's order (regime key base 3, shaft 0 first)."""
    nb = len(plant.backlash_shafts)
    blocks = []
    for idx in range(3**nb):
        key = tuple((idx // 3**j) % 3 - 1 for j in range(nb))
        r = plant.regimes[key]
        blocks += [
            r.phi.ravel(),
            r.g_old,
            r.g_new,
            r.gam.ravel(),
            r.c_tau,
            [r.tau_offset],
            r.offsets,
        ]
    return np.ascontiguousarray(np.concatenate([np.asarray(b, dtype=float) for b in blocks]))


def _double_parameters(inp: LoopInputs, impl: Implementation | None) -> NDArray[np.float64]:
    """The kernel's float64 constants: step, limits, regulator gains, starting values, scales."""

    p = inp.plant
    sp = inp.speed
    rec0, filt0, tau_sr0 = 0.0, 0.0, inp.v0
    if inp.compensation == "rec" and impl is not None:
        rec0 = ReferenceFilter(impl, inp.filter_input0).steady_output
        tau_sr0 = inp.v0 - rec0
    elif inp.compensation == "notch":
        filt0 = inp.v0
    a_ff = math.exp(-sp.ff_rate * sp.period) if sp.ff_gain else 0.0
    return np.array(
        [
            p.step,
            inp.torque_limit,
            inp.rate_limit,
            sp.k1,
            sp.k2,
            sp.k3,
            sp.ff_gain,
            sp.ff_rate,
            a_ff,
            sp.period,
            inp.pulses_per_pu_s,
            inp.adc_full_scale,
            inp.dac_clamp,
            inp.v0,
            inp.integrator0,
            inp.ff_state0,
            inp.filter_input0,
            tau_sr0,
            rec0,
            filt0,
            impl.input_scale if impl is not None else 1.0,
            impl.output_scale if impl is not None else 1.0,
            RUNAWAY_PU,
            0.0,
        ],
        dtype=float,
    )


def _integer_parameters(inp: LoopInputs, shafts: list[int]) -> NDArray[np.int64]:
    """The kernel's int64 constants: sizes, state indices, switches, the backlash shafts."""
    p = inp.plant
    sp = inp.speed
    return np.array(
        [
            inp.steps,
            p.n,
            len(shafts),
            p.i_tau_a,
            p.i_twist,
            p.i_speed,
            p.i_theta,
            -1 if p.i_sensor is None else p.i_sensor,
            p.i_speed + p.mech.load_inertia,
            p.delay_steps,
            1 if p.delay_fraction > 0.0 else 0,
            inp.n_speed,
            inp.n_tach,
            _TACH[inp.tach],
            _COMP[inp.compensation],
            inp.n_filter,
            inp.adc_bits or 0,
            1 if inp.rate_in_loop else 0,
            1 if sp.outer else 0,
            1 if sp.kind == "conventional" else 0,
            len(inp.ripple),
            *shafts,
        ],
        dtype=np.int64,
    )


def kernel_parameters(
    inp: LoopInputs, impl: Implementation | None
) -> tuple[
    NDArray[np.float64],
    NDArray[np.int64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
]:
    """(dp, ip, mats, gaps, ripple): the kernel's constant arrays of one run, in its order.

    The drive FMU (:mod:`recgen.simulate.fmu`) bakes the same arrays into its C.
    """
    p = inp.plant
    dp = _double_parameters(inp, impl)
    shafts = list(p.backlash_shafts)
    ip = _integer_parameters(inp, shafts)
    mats = _matrices(p)
    gaps = (
        np.ascontiguousarray(np.asarray(p.half_gaps, dtype=float).reshape(-1))
        if shafts
        else np.zeros(1)
    )
    ripple = np.ascontiguousarray(np.asarray(inp.ripple, dtype=float).reshape(-1))
    if ripple.size == 0:
        ripple = np.zeros(2)
    return dp, ip, mats, gaps, ripple


def _role_of(inp: LoopInputs) -> str | None:
    if inp.compensation == "off":
        return None
    return "rec" if inp.compensation == "rec" else "notch"


class KernelRun:
    """One run in C, chunk after chunk: the loop's state is carried between the calls.

    :meth:`run` takes a :class:`LoopInputs` whose per-step arrays start at its
    ``first_step`` (and the noise at ``first_tick``); successive calls must cover
    consecutive steps from 0, and then give the same traces as one call over the whole run.
    """

    def __init__(
        self,
        inp: LoopInputs,
        impl: Implementation | None,
        designed: DesignedFilters | None,
        variant: str,
    ) -> None:
        self._ffi, self._lib = _compiled(designed, _role_of(inp), variant)
        self._plant = inp.plant
        dp, ip, mats, gaps, ripple = kernel_parameters(inp, impl)
        self._constants = [dp, ip, mats, gaps, ripple, np.ascontiguousarray(inp.x0, dtype=float)]
        self._vbuf = np.zeros(inp.plant.delay_steps + 2)
        self._ds = np.zeros(_DSTATE)
        self._is = np.zeros(_ISTATE, dtype=np.int64)
        self._fs = np.zeros(max(int(self._lib.recgen_sim_filter_bytes()), 1), dtype=np.uint8)

    def run(self, inp: LoopInputs) -> dict[str, NDArray[np.float64]]:
        """The columns of steps ``first_step .. first_step + steps`` (DesignError if diverged)."""
        ffi = self._ffi
        cols = TRACE_COLUMNS + EXTRA_COLUMNS
        out = np.zeros(len(cols) * inp.steps)
        fail = np.zeros(3)
        ip = self._constants[1]
        ip[0] = inp.steps
        self._is[_Q_K0] = inp.first_step
        self._is[_Q_FIRST_TICK] = inp.first_tick
        arrays = [
            *self._constants,
            np.ascontiguousarray(inp.speed_ref, dtype=float),
            np.ascontiguousarray(inp.load, dtype=float),
            np.ascontiguousarray(inp.injection, dtype=float),
            np.ascontiguousarray(inp.adc_noise, dtype=float),
            np.ascontiguousarray(inp.adc_dropout, dtype=np.uint8),
            self._vbuf,
            out,
            fail,
            self._ds,
            self._is,
            self._fs,
        ]
        kinds = ["double *", "int64_t *"] + ["double *"] * 8 + ["uint8_t *"] + ["double *"] * 4
        kinds += ["int64_t *", "unsigned char *"]
        ptrs = [ffi.cast(t, ffi.from_buffer(a)) for t, a in zip(kinds, arrays, strict=True)]
        k = int(self._lib.recgen_sim_run(*ptrs))
        if k == -2:  # pragma: no cover - sizes are checked when the plant is built
            raise DesignError("the simulation kernel refused the model size (too many states)")
        if k >= 0:
            name = self._plant.state_names[int(fail[1])]
            raise DesignError(
                f"the simulation diverged at t = {fail[0]:.6g} s: {name} = {fail[2]:.6g} "
                f"(non-finite or beyond {RUNAWAY_PU:g} pu); the loop is unstable with these "
                "settings: lower the speed-loop rates or check the filter and the clamps"
            )
        data = out.reshape(len(cols), inp.steps)
        return {c: data[i] for i, c in enumerate(cols)}


def run_c(
    inp: LoopInputs, impl: Implementation | None, designed: DesignedFilters | None, variant: str
) -> Traces:
    """Run the loop in C; same result as :func:`~recgen.simulate.loop.run_python`."""
    columns = KernelRun(inp, impl, designed, variant).run(inp)
    return Traces({c: v.copy() for c, v in columns.items()}, inp.plant.step)
