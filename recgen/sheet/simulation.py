"""Context of the sheet's "Time simulation" section (``recgen build``'s default scenarios)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from recgen.sheet.render import fmt

if TYPE_CHECKING:
    from recgen.simulate.verdict import BuildSimulation

__all__ = ["simulation_context"]


def _cycles(x: float | None) -> str:
    return "never" if x is None else fmt(x, 3)


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{x:+.1f} %"


def _taf_events(r: Mapping[str, Any]) -> str:
    """``+0.80 pu at 0.500 s: 1.34 (0.531 s)`` per load change of the run."""
    return "; ".join(
        f"{e['load_change_pu']:+.3g} pu at {e['time_s']:.3g} s: {e['taf']:.3g} "
        f"(peak {e['peak_time_s']:.3g} s)"
        for e in r.get("taf_events") or ()
    )


def noise_gain_sentence(runs: Sequence[Mapping[str, Any]]) -> str:
    """What the REC costs in noise: its torque-reference noise against off and notch.

    Taken on the first scenario whose runs carry the figure for every compensation;
    "" when the drive file configures no sensor noise (nothing to propagate).
    """
    by: dict[str, dict[str, float]] = {}
    for r in runs:
        v = r.get("torque_reference_noise_rms_pu")
        if v is not None:
            by.setdefault(r["scenario"], {})[r["compensation"]] = v
    for scenario, vals in by.items():
        if "rec" not in vals or not ({"off", "notch"} & vals.keys()):
            continue
        if max(vals.values()) < 1e-9:
            return (
                "No sensor noise is configured ([simulation] adc_noise, a tach with counts): "
                "the REC's noise gain is not measured."
            )
        parts = [
            f"{vals[c]:.3g} pu ({c})" + (f", x{vals['rec'] / vals[c]:.3g}" if vals[c] > 0 else "")
            for c in ("off", "notch")
            if c in vals
        ]
        return (
            f"Noise: in steady state ({scenario}) the REC's torque reference carries "
            f"{vals['rec']:.3g} pu rms of propagated sensor noise, against "
            + " and ".join(parts)
            + ": the torque activity the damping costs."
        )
    return ""


def _mode(zeta: float | None, wn: float | None) -> str:
    """The least damped mode's damping ('-' when the response is not free)."""
    if zeta is None or wn is None:
        return "-"
    return fmt(zeta, 3)


def simulation_context(sim: BuildSimulation | None) -> dict[str, Any]:
    """Rows per run, the rule and the verdict; ``available`` False without a simulation."""
    if sim is None:
        return {"available": False}
    rows = [
        {
            "scenario": r["scenario"],
            "compensation": r["compensation"],
            "peak": fmt(r["peak_shaft_torque_pu"], 3),
            "taf": fmt(r["taf"], 3),
            "settle_cycles": _cycles(r["settle_cycles"]),
            "settle_s": fmt(r["settle_s"], 3),
            "damping": fmt(r["effective_damping"], 3),
            "mode": _mode(r.get("resonant_damping"), r.get("resonant_frequency_rad_s")),
            "droop": fmt(r["speed_droop_pu"], 3),
            "recovery": fmt(r["recovery_s"], 3),
            "clamps": ", ".join(
                f"{label} {fmt(r[key], 3)} s"
                for key, label in (
                    ("rate_clamp_s", "rate"),
                    ("torque_limit_s", "limit"),
                    ("dac_clamp_s", "D/A"),
                    ("backlash_s", "gap"),
                )
                if r[key]
            )
            or "-",
        }
        for r in sim.runs
    ]
    response = [
        {
            "scenario": r["scenario"],
            "compensation": r["compensation"],
            "taf_events": _taf_events(r) or "-",
            "overshoot": _pct(r.get("speed_overshoot_pct")),
            "rise": fmt(r.get("rise_time_s"), 3),
            "t63": fmt(r.get("t63_s"), 3),
            "noise_ref": fmt(r.get("torque_reference_noise_rms_pu"), 3),
            "noise_shaft": fmt(r.get("shaft_torque_noise_rms_pu"), 3),
        }
        for r in sim.runs
    ]
    return {
        "available": True,
        "rows": rows,
        "response": response,
        "noise_gain": noise_gain_sentence(list(sim.runs)),
        "rule": sim.rule,
        "passed": sim.passed,
        "variant": sim.variant,
        "failures": list(sim.failures),
        "findings": list(sim.findings),
        "speed_period": (
            ""
            if sim.speed_period_s is None
            else f"{fmt(sim.speed_period_s * 1e3, 6)} ms ({fmt(1.0 / sim.speed_period_s, 6)} Hz, "
            f"{sim.speed_period_source})"
        ),
    }
