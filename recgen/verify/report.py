"""Render a verification report (from :func:`~recgen.verify.run.verify_directory`) as text."""

from __future__ import annotations

import json
import math
from typing import Any

__all__ = ["to_json", "to_text"]


def to_json(report: dict[str, Any]) -> str:
    """Sorted-key, indented JSON (NaN/inf become null so any JSON reader takes it)."""

    def clean(v: object) -> object:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {str(k): clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        return v

    return json.dumps(clean(report), indent=2, sort_keys=True) + "\n"


def _g(v: object, fmt: str = ".3g") -> str:
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "NO"
    return format(v, fmt)


def _compiler_lines(compilers: list[dict[str, Any]]) -> list[str]:
    """One line per compiler run; a failed compile shows the tail of its log."""
    lines = []
    for c in compilers:
        if c["status"] == "ok":
            lines.append(f"  compiler [{c['variant']}] {c['version']}: ok, {' '.join(c['flags'])}")
        elif c["status"] == "skipped":
            lines.append(f"  compiler [{c['variant']}] {c['compiler']}: skipped ({c['reason']})")
        else:
            first = (c.get("log") or "").strip().splitlines()[-3:]
            lines.append(f"  compiler [{c['variant']}] {c['compiler']}: FAILED")
            lines += [f"      {x}" for x in first]
    return lines


def _error_lines(f: dict[str, Any], fixed: bool) -> list[str]:
    """Error against the float64 design: in pu and LSB for integers, against u for floats."""
    if not fixed:
        return [
            f"  error vs float64 design: max {_g(f['max_abs_error'])} pu, RMS "
            f"{_g(f['rms_error'])} pu (unit roundoff u = {_g(f.get('unit_roundoff'))})"
        ]
    lines = [
        f"  error vs float64 design: max {_g(f['max_abs_error'])} pu "
        f"({_g(f['max_error_lsb'])} LSB), RMS {_g(f['rms_error'])} pu "
        f"({_g(f['rms_error_lsb'])} LSB; 1 LSB = {_g(f['lsb_pu'])} pu)"
    ]
    scaled = [r for r in f["stimuli"].values() if "linear_range_scale" in r]
    if scaled:  # the cost-first plan: its last section saturates beyond full scale
        worst = max(r["full_scale_max_abs_error"] for r in scaled)
        lines.append(
            "    (cost-first plan: errors on the stimuli scaled so the design output "
            "peaks at 90 % of full scale; at full scale the last section saturates, "
            f"max error {_g(worst)} pu)"
        )
    return lines


def _response_lines(f: dict[str, Any]) -> list[str]:
    """Frequency response of the C, the bilinear transform's own error, the stored poles."""
    fr = f["fr"]
    lines = [
        f"  frequency response ({fr['points']} sine fits, {fr['f_min_hz']:.3g} Hz to "
        f"{fr['f_max_hz']:.4g} Hz): max {_g(f['fr_max_db_error'])} dB at "
        f"{fr['worst_db_hz']:.4g} Hz, {_g(f['fr_max_deg_error'])} deg at "
        f"{fr['worst_deg_hz']:.4g} Hz (tolerance {fr['tolerance_db']} dB / "
        f"{fr['tolerance_deg']} deg)"
    ]
    disc = f.get("discretisation")
    if disc:
        lines.append(
            f"  bilinear transform vs continuous design up to {disc['w_max_rad_s']:.4g} "
            f"rad/s: max {_g(disc['max_db'])} dB at {disc['w_at_max_db_rad_s']:.4g} rad/s, "
            f"{_g(disc['max_deg'])} deg at {disc['w_at_max_deg_rad_s']:.4g} rad/s"
        )
    quant = f.get("quantisation")
    if quant:
        poles = [r for r in quant["rows"] if r["kind"] == "pole"]
        worst = max(poles, key=lambda r: r["quantised_radius"], default=None)
        if worst is not None:
            lines.append(
                f"  quantised poles: max radius {quant['max_pole_radius']:.6f}; "
                f"{worst['designed_frequency_rad_s']:.4g} rad/s pole damping "
                f"{worst['designed_damping']:.6f} designed, {worst['quantised_damping']:.6f} "
                f"stored ({len(quant['rows'])} roots listed in the JSON report)"
            )
    return lines


def _overflow_lines(f: dict[str, Any], fixed: bool) -> list[str]:
    """The overflow proof, its tightest nodes, and how near the worst-case input came."""
    if not fixed:
        return ["  overflow: n/a (float)"]
    if f["overflow_free"] is None:
        return []
    nodes = {k: v for k, v in f["headroom_bits_per_node"].items() if k != "out"}
    tightest = sorted(nodes.items(), key=lambda kv: kv[1])[:3]
    lines = [
        f"  overflow: proved free {_g(f['overflow_free'])}, headroom "
        f"{_g(f['headroom_bits'])} bits (tightest: "
        + ", ".join(f"{k} {val:.3g}" for k, val in tightest)
        + ")"
    ]
    if f["bounds_hold"] is not None:
        lines.append(
            f"  worst-case input reached {_g(f['worst_case_reach'], '.4f')} of the proved "
            f"bound; every node within its bound on every stimulus: {_g(f['bounds_hold'])}"
        )
    return lines


def _limit_cycle_line(f: dict[str, Any], fixed: bool) -> str:
    """The zero-input tail after an impulse, against its bound."""
    lc = f["limit_cycle"]
    if fixed:
        return (
            f"  zero-input limit cycle after full-scale impulse: {_g(lc['max_lsb'])} LSB "
            f"after {lc['settle_samples']} samples (bound {_g(lc['bound_lsb'])} LSB)"
        )
    return (
        f"  zero-input tail after full-scale impulse: {_g(lc['max_pu'])} pu after "
        f"{lc['settle_samples']} samples (bound {_g(lc['bound_pu'])} pu: "
        f"{lc['formula']})"
    )


def _init_steady_line(f: dict[str, Any], fixed: bool) -> str:
    """The steady-state start: the worst case in LSB (integers) or against its bound (floats)."""
    st = f["init_steady"]
    if fixed:
        worst_dev = max(c["max_deviation_lsb"] for c in st["cases"])
        worst_dc = max(c["dc_error_lsb"] for c in st["cases"])
        return (
            f"  init_steady: output moved {_g(worst_dev)} LSB, off DC gain by "
            f"{_g(worst_dc)} LSB (bounds {_g(st['max_deviation_bound_lsb'])} / "
            f"{_g(st['dc_error_bound_lsb'])})"
        )
    w = max(st["cases"], key=lambda c: c["dc_error_pu"] / max(c["dc_error_bound_pu"], 1e-300))
    return (
        f"  init_steady: output moved {_g(w['max_deviation_pu'])} pu, off the stored "
        f"DC gain by {_g(w['dc_error_pu'])} pu (bounds "
        f"{_g(w['max_deviation_bound_pu'])} / {_g(w['dc_error_bound_pu'])} pu: "
        f"{st['formula']})"
    )


def _filter_lines(f: dict[str, Any]) -> list[str]:
    """One filter's block: its verdict, then one line per check, then its failures."""
    lines = ["", f"{f['name']} [{f['variant']}]: {'PASS' if f['passed'] else 'FAIL'}"]
    if "samples" not in f:
        return lines + [f"  ! {x}" for x in f["failures"]]
    lines.append(
        f"  bit-exact vs integer model: {_g(f['bit_exact'])} "
        f"({f['samples_per_kind']} samples x {len(f['stimuli'])} stimuli: "
        f"{', '.join(f['stimuli'])})"
    )
    fixed = f.get("lsb_pu") is not None
    lines += _error_lines(f, fixed)
    lines += _response_lines(f)
    lines += _overflow_lines(f, fixed)
    lines.append(_limit_cycle_line(f, fixed))
    lines.append(_init_steady_line(f, fixed))
    lines += [f"  ! {x}" for x in f["failures"]]
    return lines


def to_text(report: dict[str, Any]) -> str:
    """A readable report: one block per filter, one line per check, verdict last."""
    lines = [f"recgen verify {report['directory']}"]
    lines += _compiler_lines(report["compilers"])
    for f in report["filters"]:
        lines += _filter_lines(f)
    lines += _core_lines(report.get("cortex_m"))
    n_ok = sum(1 for f in report["filters"] if f["passed"])
    lines.append("")
    verdict = f"{n_ok} of {len(report['filters'])} filters pass every check"
    if report.get("cortex_m_failures"):
        verdict += f"; {len(report['cortex_m_failures'])} differ on an emulated core"
    lines.append(f"{'PASS' if report['passed'] else 'FAIL'}: {verdict}")
    return "\n".join(lines) + "\n"


def _core_lines(entries: list[dict[str, Any]] | None) -> list[str]:
    """The ``--core`` runs: per core and filter, bit-exactness and the cost per sample."""
    if not entries:
        return []
    compiler = next((e["compiler"] for e in entries if "compiler" in e), "arm-none-eabi-gcc")
    lines = [
        "",
        f"on the emulated core ({compiler}, strict flags; recgen.cortexm): every output word "
        "against the reference model (integer model; float model for f32) on white noise and "
        "the worst-case input of each section output and the output stage",
    ]
    for e in entries:
        head = f"  {e['core']} {e['filter']} [{e['variant']}]"
        if "skipped" in e:
            lines.append(f"{head}: skipped ({e['skipped']})")
        elif "error" in e:
            lines.append(f"{head} {e['opt']}: FAILED: did not cross-compile or run: {e['error']}")
        else:
            lines.append(
                f"{head} {e['opt']}: bit-exact vs reference model: {_g(e['bit_exact'])}; "
                f"_step {e['step_instructions_per_call']:.1f} instructions per call "
                f"({e['step_cycles_per_call']:.1f} cycles est.), _process "
                f"{e['process_instructions_per_sample']:.1f} per sample in a block "
                f"({e['process_cycles_per_sample']:.1f} cycles est.), code {e['code_bytes']} bytes"
            )
    return lines
