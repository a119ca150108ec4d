"""The Python API for notebooks and scripts: ``recgen.load``, ``recgen.build`` (docs/api.md).

:func:`load` validates a drive file, or a dict of its TOML sections, exactly as
the command line does; :func:`build` runs every stage once
(:func:`recgen.pipeline.make_build`) and returns the frozen build record as a
:class:`Result`, which adds only accessors: the plant, the closed speed loops and
every filter as python-control objects (``dt`` set for the discrete ones), the
filters' SOS arrays, and a rich display for Jupyter. Nothing is designed twice:
the accessors assemble what the build holds.
"""

from __future__ import annotations

import html
import os
from collections.abc import Mapping
from dataclasses import fields
from typing import TYPE_CHECKING, Any

import control
import numpy as np
from threadpoolctl import threadpool_limits

from recgen.config.loader import load_config, parse_sections
from recgen.core.drive import Drive
from recgen.core.errors import InputError
from recgen.core.names import CMSIS_VARIANTS, VARIANTS
from recgen.core.record import Build
from recgen.design.delay_budget import loop_regulator
from recgen.design.loop_plant import plant_model
from recgen.models.pade import pade_delay
from recgen.models.plant import drive_plant
from recgen.models.speed_regulator import speed_gains
from recgen.pipeline import make_build, parse_variants
from recgen.sheet.figures import root_loci_plot

if TYPE_CHECKING:
    from recgen.core.filters import ContinuousFilter
    from recgen.design.notch import NotchDesign
    from recgen.design.rec import RecDesign

__all__ = ["load", "build", "Result", "COMPENSATIONS"]

#: The closed speed loops :attr:`Result.loops` assembles: without a filter, with each.
COMPENSATIONS = ("none", "rec", "notch")


def load(source: str | os.PathLike[str] | Mapping[str, Any]) -> Drive:
    """Read and validate a drive: a drive file's path, or a dict of its TOML sections.

    Parameters
    ----------
    source : str, os.PathLike or Mapping
        A drive ``.toml`` file, or ``{section: {key: value}}`` as ``tomllib``
        reads one (quantities as text with units, e.g. ``"150 rpm"``).

    Returns
    -------
    Drive
        The validated drive in per unit (the same record ``recgen build`` makes).

    Raises
    ------
    InputError
        Every problem of the drive at once, naming the section, key and fix,
        as the command line reports them.
    """
    if isinstance(source, Mapping):
        return parse_sections(source, "<dict>")
    if isinstance(source, (str, os.PathLike)):
        return load_config(os.fspath(source))
    raise InputError(
        f"recgen.load takes a drive file's path or a dict of its sections, not "
        f"{type(source).__name__}"
    )


def build(
    drive: Drive | str | os.PathLike[str] | Mapping[str, Any],
    variants: tuple[str, ...] | list[str] | str = VARIANTS,
) -> Result:
    """Design, vet and quantise a drive once, as ``recgen build`` does (without writing files).

    Parameters
    ----------
    drive : Drive, str, os.PathLike or Mapping
        A :class:`~recgen.core.drive.Drive` from :func:`load`, or what :func:`load` takes.
    variants : sequence of str or str, optional
        The number formats to emit (``"f64"``, ``"f32"``, ``"q31"``, ``"q15"``
        or ``"all"``); the vetting samples every loop with all four anyway.

    Returns
    -------
    Result
        The frozen build record (:class:`recgen.core.record.Build`) with its accessors.

    Raises
    ------
    InputError
        A drive that does not validate, or an unknown variant.
    DesignError
        A filter that cannot be designed.
    """
    if not isinstance(drive, Drive):
        drive = load(drive)
    asked = [variants] if isinstance(variants, str) else list(variants)
    cmsis = [v for v in asked if v in CMSIS_VARIANTS or v == "cmsis"]
    if cmsis:
        raise InputError(
            f"recgen.build variants {cmsis[0]!r}: the CMSIS-DSP variants are folders for "
            "CMSIS's own kernels, not a build record; give f64, f32, q31, q15 or all here, and "
            f"write them with `recgen generate CONFIG --variant {cmsis[0]}` (docs/cmsis.md)"
        )
    chosen = parse_variants(asked)
    # One BLAS thread: on 5-40-state matrices OpenBLAS's pool costs more than it gives
    # (recgen.cli sets it before numpy is imported; a notebook has imported numpy already)
    with threadpool_limits(limits=1, user_api="blas"):
        made = make_build(drive, chosen)
    return Result(**{f.name: getattr(made, f.name) for f in fields(made)})


def _sos_ss(sos: np.ndarray, dt: float) -> control.StateSpace:
    """A discrete cascade of second-order sections as one state space (no polynomial product)."""
    out = None
    for row in np.asarray(sos, dtype=float):
        sec = control.tf2ss(control.tf(row[:3], row[3:], dt))
        out = sec if out is None else sec * out
    return out


class Result(Build):
    """A :class:`recgen.core.record.Build` with python-control objects, SOS arrays and a display.

    Every field of the build record is there (``drive``, ``filters``, ``design``,
    ``rec``, ``notch`` ...); the methods below only read them. Signals are per
    unit, time in seconds, frequencies in rad/s.
    """

    __slots__ = ()

    # ------------------------------------------------------------------ plant
    @property
    def plant(self) -> control.StateSpace:
        """The drive plant: inputs ``tau_ref``, ``tau_load``; outputs ``tau_s``, ``w_motor``,
        ``w_load``; torque lag and the loops' delay (Pade) included.

        Returns
        -------
        control.StateSpace
            Continuous (``dt = 0``), per unit.
        """
        return drive_plant(self.drive.mechanics, loop_regulator(self.drive), delay="pade")

    @property
    def loops(self) -> dict[str, control.StateSpace]:
        """The closed speed loops at the configured rates, one per compensation.

        ``{"none": ..., "rec": ..., "notch": ...}`` (a filter not designed is
        left out): speed reference in; motor speed and shaft torque out; every
        loop closed as the vetting closes it (REC around the shaft torque, notch
        at the inner regulator's output, the loops' delay as its Pade model).

        Returns
        -------
        dict of str to control.StateSpace
            Continuous, inputs ``w_ref``, outputs ``w_motor``, ``tau_s``.
        """
        filters: dict[str, RecDesign | NotchDesign | None] = {"rec": self.rec, "notch": self.notch}
        out = {"none": self._loop("none", None)}
        for comp in ("rec", "notch"):
            made = filters[comp]
            if made is not None:
                out[comp] = self._loop(comp, made.filter)
        return out

    def _loop(self, compensation: str, filt: ContinuousFilter | None) -> control.StateSpace:
        drive = self.drive
        plant = plant_model(drive.mechanics, loop_regulator(drive))
        jt = drive.mechanics.total_inertia
        derate = self.rec_derate if compensation == "rec" else 1.0
        g = speed_gains(drive.speed_regulator, jt, derate)
        n = plant.a.shape[0]
        blocks = [
            control.ss(
                plant.a,
                plant.b.reshape(n, 1),
                np.vstack([plant.c_tau, plant.c_w]),
                np.zeros((2, 1)),
                inputs=["u_d"],
                outputs=["tau_s", "w_motor"],
                name="plant",
            ),  # fmt: skip
            control.ss(
                pade_delay(plant.delay, plant.pade_order),
                inputs=["v"],
                outputs=["u_d"],
                name="delay",
            ),  # fmt: skip
        ]
        # outer regulator on the speed error (one integrator); work-torque: plus K2 w_ref
        s = control.tf("s")
        c_o = g.k1 * (1 / s + g.k2) if g.kind == "conventional" else g.k1 / s
        k_ref = 0.0 if g.kind == "conventional" else g.k2
        blocks += [
            control.summing_junction(["w_ref", "-w_motor"], "speed_error", name="outer_error"),
            control.ss(c_o, inputs=["speed_error"], outputs=["u_fb"], name="c_o"),
            control.ss([], [], [], [[k_ref]], inputs=["w_ref"], outputs=["u_ref"], name="k_ref"),
            control.summing_junction(["u_fb", "u_ref", "-w_motor"], "e", name="inner_error"),
            control.ss([], [], [], [[g.k3]], inputs=["e"], outputs=["e_in"], name="k3"),
        ]
        terms = ["n_out"]
        if compensation == "notch":
            assert filt is not None  # loops() passes the notch's filter
            blocks.append(_filter_ss(filt, ["e_in"], ["n_out"], "notch"))
        else:
            blocks.append(control.ss([], [], [], [[1.0]], inputs=["e_in"], outputs=["n_out"],
                                     name="no_notch"))  # fmt: skip
        if compensation == "rec":
            assert filt is not None  # loops() passes the REC's filter
            blocks.append(_filter_ss(filt, ["tau_s"], ["r_out"], "rec"))
            terms.append("r_out")
        if g.feedforward is not None:
            wf = g.feedforward
            ff = control.ss(jt * wf * s / (s + wf), inputs=["w_ref"], outputs=["ff"], name="ff")
            blocks.append(ff)
            terms.append("ff")
        blocks.append(control.summing_junction(terms, "v", name="torque_reference"))
        return control.interconnect(
            blocks,
            inplist=["w_ref"],
            outlist=["w_motor", "tau_s"],
            inputs=["w_ref"],
            outputs=["w_motor", "tau_s"],
            name=f"speed_loop_{compensation}",
        )

    # ------------------------------------------------------------------ filters
    def filter_ss(self, role: str, variant: str | None = None) -> control.StateSpace:
        """One filter as a python-control state space.

        Parameters
        ----------
        role : str
            ``"rec"`` or ``"notch"``.
        variant : str, optional
            None: the continuous design (``dt = 0``, from its zpk in sections of
            at most second order). ``"discrete"``: the bilinear transform,
            unquantised. ``"f64"``, ``"f32"``, ``"q31"``, ``"q15"``: the stored
            coefficients of that variant. The discrete ones have ``dt`` set to
            the sample time; all are per unit in and out.

        Returns
        -------
        control.StateSpace
            Input ``u``, output ``y`` (continuous), or the discrete cascade of sections.
        """
        rec = self.filter(role)
        if variant is None:
            return _filter_ss(rec.continuous, ["u"], ["y"], role)
        return _sos_ss(self.sos(role, variant), rec.continuous.sample_time)

    def sos(self, role: str, variant: str = "discrete") -> np.ndarray:
        """A filter's second-order sections, per unit in and out (scipy's layout).

        Parameters
        ----------
        role : str
            ``"rec"`` or ``"notch"``.
        variant : str, optional
            ``"discrete"`` (the unquantised design) or a variant: its stored
            coefficients' exact values.

        Returns
        -------
        numpy.ndarray
            Shape (sections, 6): ``b0 b1 b2 1 a1 a2`` per row, the output gain
            folded into the last row (``scipy.signal.sosfilt`` runs it).
        """
        rec = self.filter(role)
        if variant == "discrete":
            impl = next(iter(rec.implementations.values()), None)
            if impl is None:
                raise InputError(f"{rec.prefix}: no variant was realised: {rec.errors}")
            return impl.design_sos()
        if variant not in VARIANTS:
            raise InputError(f"variant {variant!r}: expected discrete, {', '.join(VARIANTS)}")
        return rec.implementation(variant).quantised_sos()

    def systems(self) -> dict[str, Any]:
        """Every python-control object of the build in one dict (for export and scripts).

        Returns
        -------
        dict
            ``plant``, ``loops`` (by compensation) and per role
            ``{"continuous", "discrete", <variant>...}``.
        """
        out: dict[str, Any] = {"plant": self.plant, "loops": self.loops}
        for f in self.filters:
            per = {
                "continuous": self.filter_ss(f.role),
                "discrete": self.filter_ss(f.role, "discrete"),
            }
            for v in VARIANTS:
                if v in f.implementations:
                    per[v] = self.filter_ss(f.role, v)
            out[f.role] = per
        return out

    # ------------------------------------------------------------------ display
    def _repr_html_(self) -> str:
        """Jupyter's display: the summary table, the loops' verdicts and the root loci."""
        esc = html.escape
        rows = []
        for f in self.filters:
            cf = f.continuous
            for v in VARIANTS:
                impl = f.implementations.get(v)
                crc = f"0x{impl.crc32:08X}" if impl is not None else "-"
                sections = len(impl.sections) if impl is not None else "-"
                note = "emitted" if v in self.variants else ""
                if v in f.errors:
                    note = f.errors[v]
                rows.append(
                    f"<tr><td><code>{esc(f.prefix)}</code></td><td>{v}</td><td>{sections}</td>"
                    f"<td>{cf.sample_time * 1e3:g} ms</td><td><code>{crc}</code></td>"
                    f"<td>{esc(note)}</td></tr>"
                )
        parts = [
            f"<div class='recgen-build'><h3>recgen build: <code>{esc(self.drive.name)}</code></h3>",
            f"<p>design sha256 <code>{self.drive_sha256[:16]}</code>&hellip;, variants "
            f"{esc(', '.join(self.variants))}</p>",
            "<table><thead><tr><th>filter</th><th>variant</th><th>sections</th>"
            "<th>sample time</th><th>CRC-32</th><th></th></tr></thead><tbody>",
            *rows,
            "</tbody></table>",
        ]
        design = self.design
        if design is not None:
            loop_rows = [
                f"<tr><td>{esc(lr.compensation)}</td><td>{lr.inner_rad_s:g}/{lr.outer_rad_s:g}"
                f"</td><td>{esc(lr.verdict)}</td><td>{_fmt(lr.min_resonant_damping)}</td></tr>"
                for lr in design.loops
                if lr.configured
            ]
            parts += [
                "<table><thead><tr><th>loop</th><th>rates (rad/s)</th><th>verdict</th>"
                "<th>least resonant damping</th></tr></thead><tbody>",
                *loop_rows,
                "</tbody></table>",
            ]
            failures = list(design.failures)
            if failures:
                parts.append("<ul>" + "".join(f"<li>{esc(x)}</li>" for x in failures) + "</ul>")
            parts += self._loci_svgs()
        parts.append("</div>")
        return "\n".join(parts)

    def _loci_svgs(self) -> list[str]:
        w0 = float(self.drive.mechanics.resonance)
        return [
            root_loci_plot(f"loci-{lo.compensation}", lo, w0)
            for lo in (self.design.loci if self.design is not None else ())
        ]


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"


def _filter_ss(
    filt: ContinuousFilter, inputs: list[str], outputs: list[str], name: str
) -> control.StateSpace:
    """A ContinuousFilter's real section-cascade realisation as a named python-control ss."""
    r = filt.state_space()
    return control.ss(r.a, r.b, r.c, r.d, inputs=inputs, outputs=outputs, name=name)
