"""The closed-loop drive as one FMI 2.0 / 3.0 co-simulation source FMU (docs/fmu.md).

``recgen simulate``'s loop (:mod:`recgen.simulate.kernel`: plant, speed
regulator, tach, A/D, limits and the generated REC in f64) with the speed
reference, the load torque and a torque injection as inputs and the motor
speed, load speed and shaft torque as outputs, one plant step per
``doStep``. The constants are exactly the arrays the kernel is given for the
drive file's ``load_step`` scenario (:func:`~recgen.simulate.kernel.kernel_parameters`),
so the FMU driven with that scenario's profiles gives its trace.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from recgen import __version__
from recgen.core.errors import DesignError, InputError
from recgen.core.scenarios import scenario_by_name, settings_of
from recgen.fmu import FMI_VERSIONS, FMU_FOLDER, guid_of, source_fmu, variable
from recgen.simulate.kernel import kernel_parameters
from recgen.simulate.runner import DesignedFilters, prepare

if TYPE_CHECKING:
    from recgen.core.record import Build
    from recgen.core.scenarios import Scenario
    from recgen.fixedpoint.formats import Implementation
    from recgen.simulate.loop import LoopInputs

__all__ = ["DRIVE_VARIANT", "drive_fmu", "drive_fmus"]

#: (LoopInputs, Implementation, Scenario) of the REC f64 run of the load step.
_LoadStep = tuple["LoopInputs", "Implementation", "Scenario"]  # noqa: UP037 - runtime alias

#: The REC variant in the drive FMU: the one the build's time simulation runs.
DRIVE_VARIANT = "f64"


def _hex(values: ArrayLike) -> list[str]:
    """C literals that read back as exactly these doubles (hexadecimal floats)."""
    out = []
    for v in np.asarray(values, dtype=float).reshape(-1):
        f = float(v)
        if f == float("inf"):
            out.append("HUGE_VAL")
        elif f == float("-inf"):
            out.append("(-HUGE_VAL)")
        else:
            out.append(f.hex())
    return out


def _load_step_inputs(build: Build) -> _LoadStep:
    """(LoopInputs, Implementation, Scenario) of the REC f64 run of the load_step scenario."""

    settings = settings_of(build.drive)
    scenario = scenario_by_name(settings, "load_step")
    designed = DesignedFilters.of(build)
    inputs, impl = prepare(build.drive, settings, scenario, "rec", designed, DRIVE_VARIANT)
    if impl is None:  # pragma: no cover - a rec run always has its implementation
        raise DesignError("the drive FMU's REC has no implementation")
    return inputs, impl, scenario


def drive_fmu(
    build: Build, files: Mapping[str, str], fmi: str, run: _LoadStep | None = None
) -> bytes:
    """The drive FMU (zip bytes) for FMI ``fmi``; ``files``: the f64 variant folder's texts.

    ``run``: the (LoopInputs, Implementation, Scenario) of the load step, if already made.
    """

    inputs, impl, scenario = run if run is not None else _load_step_inputs(build)
    dp, ip, mats, gaps, ripple = kernel_parameters(inputs, impl)
    prefix = build.filter("rec").prefix
    ident = f"{build.drive.name}_drive"
    wrapper = f"{ident}_fmi{fmi}.c"
    header, source = f"{prefix}.h", f"{prefix}.c"
    copied = {n: files[n] for n in (header, source, "recgen_runtime.h")}
    h = float(inputs.plant.step)
    consts = {
        "dp": _hex(dp),
        "ip": [str(int(v)) for v in ip],
        "mats": _hex(mats),
        "gaps": _hex(gaps),
        "ripple": _hex(ripple),
        "x0": _hex(inputs.x0),
    }
    texts = [*copied.values(), *("|".join(v) for v in consts.values())]
    w0, l0 = float(inputs.speed_ref[0]), float(inputs.load[0])
    wm0, wl0 = float(inputs.x0[int(ip[5])]), float(inputs.x0[int(ip[8])])  # I_IW, I_ILOAD
    T = impl.sample_time
    ctx: dict[str, Any] = {
        "core_template": "fmu_drive_core.c.j2",
        "version": __version__,
        "wrapper": wrapper,
        "sources": [wrapper, source],
        "prefix": prefix,
        "header": header,
        "source": source,
        "variant": DRIVE_VARIANT,
        "model_identifier": ident,
        "guid": guid_of(ident, texts),
        "sample_time": repr(h),
        "stop_time": repr(float(scenario.duration)),
        "n_states": str(int(inputs.plant.n)),
        "n_buffer": str(int(inputs.plant.delay_steps) + 2),
        "n_ripple": str(len(inputs.ripple)),
        "n_backlash": str(len(inputs.plant.backlash_shafts)),
        "speed0": w0.hex(),
        "load0": l0.hex(),
        "description": (
            f"recgen closed-loop drive {build.drive.name}: the recgen simulate loop (plant, "
            f"speed regulator, sensors, limits) with the generated REC {prefix} "
            f"({DRIVE_VARIANT}, every {T!r} s); one doStep of {h!r} s is one plant step; "
            f"starts in steady state at {w0!r} pu speed and {l0!r} pu load; no A/D noise"
        ),
        **consts,
    }
    ctx["variables"] = [
        variable("time", 0, "independent", "simulation time", unit="s"),
        variable("speed_reference", 1, "input", "speed reference, pu", start=repr(w0), unit="pu"),
        variable("load_torque", 2, "input", "load torque, pu", start=repr(l0), unit="pu"),
        variable(
            "torque_injection",
            3,
            "input",
            "added to the torque reference before the torque limit and the delay, pu",
            start="0",
            unit="pu",
        ),
        variable("motor_speed", 4, "output", "motor speed at t, pu", start=repr(wm0), unit="pu"),
        variable("load_speed", 5, "output", "load speed at t, pu", start=repr(wl0), unit="pu"),
        variable(
            "shaft_torque",
            6,
            "output",
            "torque of the sensor shaft at t, pu",
            start=repr(_shaft_torque0(inputs)),
            unit="pu",
        ),
    ]
    return source_fmu(fmi, ctx, copied)


def _shaft_torque0(inputs: LoopInputs) -> float:
    """The shaft torque at t_0, summed in the C's order (so the start value is its value)."""
    r = inputs.plant.regime_of(inputs.x0)
    total = 0.0
    for c, x in zip(r.c_tau, inputs.x0, strict=True):
        total += float(c) * float(x)
    return total + float(r.tau_offset)


def drive_fmus(
    build: Build, files: Mapping[str, str], fmi_versions: Iterable[str] = FMI_VERSIONS
) -> dict[str, bytes]:
    """The closed-loop drive FMUs of a build (its REC in f64 in ``recgen simulate``'s loop).

    Parameters
    ----------
    build : recgen.core.record.Build
        The build record (:func:`recgen.pipeline.make_build`) with the f64 variant.
    files : Mapping of str to str
        The f64 variant folder's texts by file name (:func:`recgen.pipeline.emit_variant`).
    fmi_versions : iterable of str, optional
        ``"2"``, ``"3"`` or both (the default).

    Returns
    -------
    dict of str to bytes
        ``{"fmu/fmi<N>/<drive>_drive.fmu": zip bytes}``; empty without a REC, without
        its f64 files, or when the simulation cannot run the drive's load step.
    """
    if "rec" not in {f.role for f in build.filters} or not files:
        return {}
    try:
        run = _load_step_inputs(build)
        return {
            f"{FMU_FOLDER}/fmi{v}/{build.drive.name}_drive.fmu": drive_fmu(build, files, v, run)
            for v in fmi_versions
        }
    except (DesignError, InputError):
        return {}  # a loop the simulation cannot run: the sheet's simulation section says why
