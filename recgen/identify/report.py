"""The identification's outputs: the JSON report and the drive TOML ``recgen build`` reads.

The TOML gives ``[mechanics]`` in the statistics form (what a site measures)
and ``[torque_regulator]`` as the regulator the fit chose (``order = 2`` with
its ``damping`` when the second-order one fitted clearly better) and its
delay, each value followed by its standard error as a comment. The drive
file's other sections come from the ``--closed-loop`` drive (its speed
regulator is the one that ran; its mechanics and torque regulator are
replaced), with its comments and layout (tomlkit); without one, a
conventional speed regulator at 20/10 rad/s is written and marked as not
measured.
"""

from __future__ import annotations

import json
import math
import re
import textwrap
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import tomlkit

from recgen.config import parse_config
from recgen.core.errors import InputError
from recgen.core.names import MAX_DRIVE_NAME_LENGTH, drive_name_problem
from recgen.identify.adequacy import judge
from recgen.identify.fit import (
    Fit,
    Identification,
    chain_from_modes,
    mode_count,
    model_response,
    modes_of,
)

if TYPE_CHECKING:
    from numpy.typing import NDArray
    from tomlkit import TOMLDocument

    from recgen.identify.adequacy import Adequacy
    from recgen.identify.traces import Trace

__all__ = ["report_dict", "drive_toml", "drive_name_for", "frf_csv"]


def drive_name_for(stem: str) -> str:
    """A valid drive name (:func:`recgen.core.names.drive_name_problem`) from a trace's file stem.

    A stem the rules refuse as it is (a C keyword, ``recgen...``) is prefixed ``drive_``.
    """
    name = re.sub(r"[^A-Za-z0-9]+", "_", stem).strip("_")
    name = re.sub(r"_+", "_", name)
    if not name or not name[0].isalpha():
        name = f"drive_{name}".rstrip("_")
    name = name[:MAX_DRIVE_NAME_LENGTH].rstrip("_")
    if drive_name_problem(name) is not None:
        name = f"drive_{name}"[:MAX_DRIVE_NAME_LENGTH].rstrip("_")
    return name


def _fit_dict(fit: Fit) -> dict[str, float]:
    v, e = fit.values, fit.stderr
    out: dict[str, float] = {
        "torque_regulator_order": fit.order,
        "torque_bandwidth_rad_s": v["bandwidth"],
        "torque_bandwidth_rad_s_stderr": e["bandwidth"],
        "delay_s": v["delay"],
        "delay_s_stderr": e["delay"],
        "delay_sequential_s": fit.sequential_delay,
        "chi2": fit.chi2,
        "reduced_chi2": fit.reduced_chi2,
        "fit_rms_db": fit.rms_db,
        "fit_rms_deg": fit.rms_deg,
    }
    if fit.order == 2:
        out["regulator_damping"] = v["regulator_damping"]
        out["regulator_damping_stderr"] = e["regulator_damping"]
    return out


def report_dict(
    ident: Identification,
    trace: Trace,
    closed_loop_path: str | None,
    adequacy: Adequacy | None = None,
) -> dict[str, Any]:
    """The ``--json`` object: the contract's keys first, then how they were found.

    ``adequacy`` (:class:`~recgen.identify.adequacy.Adequacy`, judged here when None)
    becomes the ``adequacy`` object.
    """
    if adequacy is None:
        adequacy = judge(ident, trace)
    fit = ident.fit
    v, e = fit.values, fit.stderr
    frf = ident.frf
    torque = frf.has_torque
    out: dict[str, Any] = {
        "resonance_rad_s": v["resonance"],
        "resonance_rad_s_stderr": e["resonance"],
        "antiresonance_rad_s": v["antiresonance"],
        "antiresonance_rad_s_stderr": e["antiresonance"],
        "inertia_pu_s": v["inertia"],
        "inertia_pu_s_stderr": e["inertia"],
        "damping_ratio": v["damping_ratio"],
        "damping_ratio_stderr": e["damping_ratio"],
        "torque_bandwidth_rad_s": v["bandwidth"],
        "torque_bandwidth_rad_s_stderr": e["bandwidth"],
        "delay_s": v["delay"],
        "delay_s_stderr": e["delay"],
        "torque_regulator_order": fit.order,
        "torque_regulator_order_stderr": 0.0,
        "torque_regulator_damping": v.get("regulator_damping"),
        "torque_regulator_damping_stderr": e.get("regulator_damping"),
        "fit_rms_db": fit.rms_db,
        "coherence_min": ident.coherence_min,
        # how
        "fit_rms_deg": fit.rms_deg,
        "fit_percent_torque": fit.torque_fit_percent if torque else None,
        "fit_percent_speed": fit.speed_fit_percent,
        "reduced_chi2": fit.reduced_chi2,
        # without the shaft torque the speed sensor's lag is inside delay_s: not reported
        "speed_sensor_delay_s": v["speed_delay"] if torque else None,
        "speed_sensor_delay_s_stderr": e["speed_delay"] if torque else None,
        "output_kind": trace.output_kind,
        "shaft_torque_logged": torque,
        "delay_sequential_s": fit.sequential_delay,
        "delay_joint_s": v["delay"],
        "delay_agreement_s": abs(fit.sequential_delay - v["delay"]),
        "frf_method": frf.method,
        "frf_window": frf.window,
        "frf_averages": frf.averages,
        "frf_segment_samples": frf.segment_samples,
        "prbs_period_samples": frf.period_samples,
        "sample_time_s": frf.sample_time,
        "sampling_jitter": trace.jitter,
        "fitted_bins": ident.fitted_bins,
        "fitted_band_rad_s": [float(frf.w[ident.fitted].min()), float(frf.w[ident.fitted].max())],
        "trace": trace.source,
        "columns": dict(sorted(trace.columns.items())),
        "closed_loop": closed_loop_path,
        "orders": {str(k): _fit_dict(f) for k, f in sorted(ident.fits.items())},
        "trade_off": _trade_off(ident),
        "adequacy": adequacy.as_dict(),
        "notes": list(ident.notes),
        "modes": _modes_list(fit),
        "modes_observed_up_to_rad_s": float(frf.w[ident.fitted].max()),
        "modes_above_band": "not observed",
    }
    return out


def _trade_off(ident: Identification) -> dict[str, float | int | str]:
    """``trade_off``: what the first-order regulator costs in delay against the second."""
    first, second = ident.fits[1], ident.fits[2]
    return {
        "first_order_delay_s": first.values["delay"],
        "second_order_delay_s": second.values["delay"],
        "extra_delay_of_first_order_s": first.values["delay"] - second.values["delay"],
        "chi2_ratio_second_to_first": second.chi2 / first.chi2,
        "chosen_order": ident.chosen,
        "rule": "second order only when its chi-square is below 0.8 of the first's "
        "and none of its values is at a search bound",
    }


def _modes_list(fit: Fit) -> list[dict[str, float]]:
    """``modes[]``: every mode fitted, lowest first, each with its standard errors."""
    out: list[dict[str, float]] = []
    for k in range(1, mode_count(fit.values) + 1):
        suffix = "" if k == 1 else f"_{k}"
        item: dict[str, float] = {}
        for key, json_key in (("resonance", "resonance_rad_s"),
                              ("antiresonance", "antiresonance_rad_s"),
                              ("damping_ratio", "damping_ratio")):  # fmt: skip
            item[json_key] = fit.values[key + suffix]
            item[json_key + "_stderr"] = fit.stderr[key + suffix]
        out.append(item)
    return out


def _num(x: float) -> str:
    """Six significant figures, as TOML accepts them (no 'inf', no trailing dot)."""
    text = f"{x:.6g}"
    if "e" in text and "." not in text.split("e")[0]:
        mant, exp = text.split("e")
        text = f"{mant}.0e{exp}"
    return text


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def _toml_table(name: str, table: Mapping[str, Any], header: str = "") -> list[str]:
    """``[name]`` with its plain keys, then its sub-tables and arrays of tables."""
    lines = [header or f"[{name}]"]
    nested: list[tuple[str, list[Mapping[str, Any]], bool]] = []  # (key, tables, an array)
    for key, value in table.items():
        if isinstance(value, dict):
            nested.append((key, [value], False))
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            nested.append((key, value, True))
        else:
            lines.append(f"{key} = {_toml_value(value)}")
    for key, tables, array in nested:
        for item in tables:
            head = f"[[{name}.{key}]]" if array else ""
            lines += ["", *_toml_table(f"{name}.{key}", item, head)]
    return lines


def drive_toml(
    ident: Identification,
    trace: Trace,
    name: str,
    closed_loop_path: str | None,
    version: str,
    adequacy: Adequacy | None = None,
) -> str:
    """The identified drive file (see the module text).

    A fit the data do not support (``adequacy`` inadequate: written under --force only)
    gets a header that says so and why.
    """
    fit, first = ident.fit, ident.fits[1]
    if fit.order == 1:
        first = fit  # with every mode fitted, when there are several
    v, e = fit.values, fit.stderr
    frf = ident.frf
    source: dict[str, Any] = {}
    if closed_loop_path is not None:
        source = tomllib.loads(Path(closed_loop_path).read_text(encoding="utf-8"))
    drive = dict(source.get("drive", {}))
    drive["name"] = drive.get("name", name)
    lines = [
        f"# recgen drive file identified by recgen identify {version} "
        f"from {Path(trace.source).name}",
        f"# FRF: {frf.method}, {frf.window} window, {frf.averages} averages of "
        f"{frf.segment_samples} samples at {_num(frf.sample_time)} s; "
        f"{ident.fitted_bins} bins fitted, coherence >= {_num(ident.coherence_min)}",
        f"# Fit: order {fit.order} regulator, rms {_num(fit.rms_db)} dB / {_num(fit.rms_deg)} deg,"
        f" reduced chi-square {_num(fit.reduced_chi2)}. Comments give +/- one standard error.",
        *_refusal_lines(adequacy),
        "",
        *_toml_table("drive", drive),
        "",
        *_mechanics_lines(fit),
        "",
        "[torque_regulator]",
    ]
    if fit.order == 2:
        lines += [
            "# second order wr^2/(s^2 + 2 zr wr s + wr^2) fitted better; the first-order fit: "
            f"{_num(first.values['bandwidth'])} rad/s, "
            f"delay {_num(first.values['delay'] * 1e3)} ms",
            "order = 2",
            f"damping = {_num(v['regulator_damping'])}  # +/- {_num(e['regulator_damping'])}",
        ]
    lines += [
        f'bandwidth = "{_num(v["bandwidth"])} rad/s"  # +/- {_num(e["bandwidth"])} rad/s',
        f'delay = "{_num(v["delay"] * 1e3)} ms"  # +/- {_num(e["delay"] * 1e3)} ms,'
        " beyond the half-sample hold of the trace",
        f"pade_order = {int(source.get('torque_regulator', {}).get('pade_order', 2))}",
        "",
    ]
    if "speed_regulator" in source:
        lines += _toml_table("speed_regulator", source["speed_regulator"])
    else:
        lines += [
            "[speed_regulator]",
            "# not measured: set the rates your drive will run",
            'type = "conventional"',
            'inner = "20 rad/s"',
            'outer = "10 rad/s"',
        ]
    for section, table in source.items():
        if section in ("drive", "mechanics", "torque_regulator", "speed_regulator"):
            continue
        if isinstance(table, dict):
            lines += ["", *_toml_table(section, table)]
    if not math.isfinite(v["resonance"]):
        raise ValueError("non-finite identified value")
    text = "\n".join(lines) + "\n"
    if closed_loop_path is None:
        return text
    return _keep_comments(text, Path(closed_loop_path).read_text(encoding="utf-8"))


#: The sections identify replaces in the drive file it extends; the rest is kept as written.
_IDENTIFIED = ("mechanics", "torque_regulator")


def _keep_comments(generated: str, source: str) -> str:
    """The ``--closed-loop`` file with its comments and layout (tomlkit), its identified
    sections replaced by those of ``generated``, under ``generated``'s header comment."""
    header, _, body = generated.partition("\n\n")
    new = tomlkit.parse(body)
    doc = tomlkit.parse(source)
    if "drive" not in doc:
        doc["drive"] = new["drive"]
    elif "name" not in doc["drive"]:
        doc["drive"]["name"] = new["drive"]["name"]
    for section in (*_IDENTIFIED, "speed_regulator"):
        if section in _IDENTIFIED or section not in doc:
            doc[section] = new[section]
    _drop_stale_design_delay(doc)
    return header + "\n\n" + tomlkit.dumps(doc).rstrip("\n") + "\n"


def _drop_stale_design_delay(doc: TOMLDocument) -> None:
    """A kept ``[rec] design_delay`` under the identified torque path's delay budget: removed.

    It over-estimated the old file's budget; the identified delay may exceed it, and a
    design delay under the budget is refused. It is left as a comment saying why.
    """
    rec = doc.get("rec")
    if rec is None or "design_delay" not in rec:
        return
    try:
        parse_config(tomlkit.dumps(doc))
    except InputError as exc:
        if "design_delay" not in str(exc):
            return
        old = rec["design_delay"]
        del rec["design_delay"]
        rec.add(
            tomlkit.comment(
                f'design_delay = "{old}" removed by recgen identify: it is under the delay '
                "budget of the identified torque path; give it again (at least the budget's "
                "total) to over-estimate on purpose"
            )
        )


def _mechanics_lines(fit: Fit) -> list[str]:
    """``[mechanics]``: the statistics form for one mode; for several, the chain of
    inertias whose motor sees them (:func:`recgen.identify.fit.chain_from_modes`)."""
    v, e = fit.values, fit.stderr
    if mode_count(v) == 1:
        return [
            "[mechanics]",
            "# identified, statistics form",
            f'resonance = "{_num(v["resonance"])} rad/s"  # +/- {_num(e["resonance"])} rad/s',
            f'antiresonance = "{_num(v["antiresonance"])} rad/s"  '
            f"# +/- {_num(e['antiresonance'])} rad/s",
            f"inertia = {_num(v['inertia'])}  # +/- {_num(e['inertia'])} s (total, per unit)",
            f"damping_ratio = {_num(min(max(v['damping_ratio'], 0.0), 0.99))}  "
            f"# +/- {_num(e['damping_ratio'])}",
        ]
    modes = modes_of(v)
    inertias, springs = chain_from_modes(v["inertia"], modes)
    # stiffness-proportional damping, matched to the first mode's damping ratio
    alpha = 2.0 * max(modes[0][2], 0.0) / modes[0][0]
    lines = [
        "[mechanics]",
        f"# identified: {len(modes)} modes seen at the motor, written as the chain of "
        f"{len(inertias)} inertias that has them (Cauer form, per unit on the motor shaft);",
        "# spring damping proportional to stiffness, matched to the first mode's damping",
    ]
    for k, (w0, wz, z) in enumerate(modes, start=1):
        suffix = "" if k == 1 else f"_{k}"
        lines.append(
            f"# mode {k}: resonance {_num(w0)} +/- {_num(e['resonance' + suffix])} rad/s, "
            f"anti-resonance {_num(wz)} +/- {_num(e['antiresonance' + suffix])} rad/s, "
            f"damping ratio {_num(z)} +/- {_num(e['damping_ratio' + suffix])}"
        )
    lines.append("mode = 1")
    names = ["motor", *(f"inertia_{k}" for k in range(2, len(inertias) + 1))]
    for name, j in zip(names, inertias, strict=True):
        lines += ["", "[[mechanics.inertia]]", f'name = "{name}"', f"inertia_pu = {_num(j)}"]
        if name == names[-1]:
            lines.append("load_share = 1.0  # the load at the far end (not identified)")
    for k, kk in enumerate(springs):
        lines += [
            "",
            "[[mechanics.spring]]",
            f'between = ["{names[k]}", "{names[k + 1]}"]',
            f"stiffness_pu = {_num(kk)}",
            f"damping_pu = {_num(alpha * kk)}",
        ]
        if k == 0:
            lines.append("sensor = true")
    return lines


def _refusal_lines(adequacy: Adequacy | None) -> list[str]:
    """Header lines: the verdict's notes, and why it was refused when written under --force."""
    if adequacy is None:
        return []
    lines: list[str] = []
    for note in adequacy.notes:
        lines += ["# " + line for line in textwrap.wrap("Note: " + note, 94)]
    if adequacy.adequate:
        return lines
    text = "REFUSED by the adequacy check, written because of --force: " + adequacy.sentence()
    return [*lines, "#", *("# " + line for line in textwrap.wrap(text, 94))]


def frf_csv(ident: Identification) -> str:
    """The measured FRFs with coherence, 95 % band and the fitted model, one row per bin.

    Columns per channel (``torque``, ``speed``): magnitude (dB), phase (deg),
    coherence, lower and upper 95 % magnitude (dB), whether the bin was
    fitted (0/1), and the model's magnitude and phase; the speed's alone when the
    trace logged no shaft torque.
    """
    frf, fit = ident.frf, ident.fit
    models = model_response(fit.values, frf.w, frf.sample_time, fit.order)
    names = ["w_rad_s"]
    cols: list[NDArray[np.float64]] = [frf.w]
    for ch, model, band in zip(("torque", "speed"), models, ident.band, strict=True):
        if ch == "torque" and not frf.has_torque:
            continue  # no shaft torque logged: speed columns only
        g = getattr(frf, ch)
        lo, hi = frf.confidence_db(ch)
        names += [f"{ch}_{k}" for k in ("db", "deg", "coherence", "lo_db", "hi_db", "fitted",
                                        "model_db", "model_deg")]  # fmt: skip
        cols += [
            20.0 * np.log10(np.abs(g)),
            np.degrees(np.angle(g)),
            getattr(frf, f"coherence_{ch}"),
            lo,
            hi,
            band.astype(float),
            20.0 * np.log10(np.abs(model)),
            np.degrees(np.angle(model)),
        ]
    rows = np.column_stack(cols)
    body = "\n".join(",".join(f"{v:.9g}" for v in row) for row in rows)
    return ",".join(names) + "\n" + body + "\n"
