"""``[mechanics]`` in any of its four forms -> per-unit two-inertia (and multi-mass) model.

The form is told from the keys (:func:`mechanics_form`); physical values are
put in per unit on the drive's bases, statistics through
:meth:`recgen.core.drive.TwoInertia.from_statistics`, and a multi-mass tree is
checked (one sensor, no loops, every inertia joined to the motor), reflected
to the motor and reduced to its equivalent two-inertia model.
"""

from __future__ import annotations

import difflib
import math
from typing import Any

from recgen.config.fields import _present, _Section
from recgen.config.problems import _Problems, _require
from recgen.config.sections import (
    MECHANICS_FORMS,
    DriveSection,
    InertiaEntry,
    MultiMassMechanics,
    PerUnitMechanics,
    PhysicalMechanics,
    SpringEntry,
    StatisticsMechanics,
)
from recgen.core.drive import MultiMass, Spring, TwoInertia
from recgen.core.errors import InputError
from recgen.models.multimass import equivalent_two_inertia

#: Load shares must add up to one within this.
_SHARE_TOLERANCE = 1e-6


def mechanics_form(raw: dict[str, Any]) -> str:
    """Which form a ``[mechanics]`` table is in, from its keys (physical by default)."""
    if "spring" in raw or isinstance(raw.get("inertia"), list):
        return "multi-mass"
    best, best_count = "physical", 0
    for form in ("physical", "per-unit", "statistics"):
        count = sum(
            1 for key in MECHANICS_FORMS[form].model_fields if key in raw and key != "damping_ratio"
        )
        if count > best_count:
            best, best_count = form, count
    return best


def _foreign_keys(form: str) -> dict[str, str]:
    """Messages for keys that belong to another mechanics form than ``form``."""
    own = set(MECHANICS_FORMS[form].model_fields)
    messages: dict[str, str] = {}
    for other, model in MECHANICS_FORMS.items():
        if other == form:
            continue
        for key in model.model_fields:
            if key not in own and key not in messages:
                messages[key] = (
                    f"belongs to the {other} form, but this [mechanics] is in the {form} "
                    f"form; give one form only"
                )
    return messages


def _bases(problems: _Problems, drive: DriveSection | None, why: str) -> tuple[float, float] | None:
    """(T_b in N m, w_b in rad/s), recording a problem for each missing base."""
    if drive is None:
        return None
    missing = False
    for key, example in (("torque_base", '"6593 lbf*in"'), ("speed_base", '"150 rpm"')):
        if getattr(drive, key) is None:
            problems.add(f"[drive] {key}", f"missing: {why} needs it (e.g. {example})")
            missing = True
    if missing:
        return None
    torque_base, speed_base = _present(drive.torque_base, drive.speed_base)
    return torque_base, speed_base


def _two_inertia(
    problems: _Problems,
    form: str,
    mech: _Section,
    drive: DriveSection | None,
) -> TwoInertia | None:
    """Per-unit two-inertia mechanics from the physical, per-unit or statistics form."""
    if form == "physical":
        assert isinstance(mech, PhysicalMechanics)
        present = _require(
            problems, "mechanics", mech, ("motor_inertia", "load_inertia", "stiffness")
        )
        bases = _bases(problems, drive, "[mechanics] in physical units")
        if not present or bases is None or not _one_damping(problems, mech, "damping"):
            return None
        tb, wb = bases
        given = _present(mech.motor_inertia, mech.load_inertia, mech.stiffness)
        j1, j2, k = (wb * v / tb for v in given)
        lpu = wb * mech.damping / tb if mech.damping is not None else None
        return _resonant(problems, "damping", _with_damping(j1, j2, k, lpu, mech.damping_ratio))
    if form == "per-unit":
        assert isinstance(mech, PerUnitMechanics)
        keys = ("motor_inertia_pu", "load_inertia_pu", "stiffness_pu")
        if not _require(problems, "mechanics", mech, keys):
            return None
        if not _one_damping(problems, mech, "damping_pu"):
            return None
        j1, j2, k = _present(mech.motor_inertia_pu, mech.load_inertia_pu, mech.stiffness_pu)
        return _resonant(
            problems, "damping_pu", _with_damping(j1, j2, k, mech.damping_pu, mech.damping_ratio)
        )
    assert isinstance(mech, StatisticsMechanics)
    if not _require(problems, "mechanics", mech, ("resonance", "antiresonance", "inertia")):
        return None
    resonance, antiresonance, inertia = _present(mech.resonance, mech.antiresonance, mech.inertia)
    if not antiresonance < resonance:
        problems.add(
            "[mechanics] antiresonance",
            f"expected a value below the resonance ({resonance:.6g} rad/s), got "
            f"{antiresonance:.6g} rad/s: a two-inertia anti-resonance sqrt(K/J2) is "
            f"always below its resonance",
        )
        return None
    return TwoInertia.from_statistics(resonance, antiresonance, inertia, mech.damping_ratio or 0.0)


def _resonant(problems: _Problems, key: str, mech: TwoInertia) -> TwoInertia | None:
    """Refuse a damping that makes the shaft mode overdamped: no resonance to compensate.

    The same check the design makes (:mod:`recgen.design.rec`), here so that every
    command, ``inspect`` first, refuses the file instead of printing a damping ratio
    of thousands.
    """
    zeta = mech.damping_ratio
    if not (math.isfinite(zeta) and zeta < 1.0):
        problems.add(
            f"[mechanics] {key}",
            f"gives a shaft damping ratio of {zeta:.6g}: the two-inertia mode is then "
            "overdamped (no resonant pair); a drivetrain's ratio is below 1 (typically "
            "0.001-0.05): check the value and its unit",
        )
        return None
    return mech


def _one_damping(problems: _Problems, mech: PhysicalMechanics | PerUnitMechanics, key: str) -> bool:
    """Refuse both a damping and a damping ratio."""
    if getattr(mech, key) is not None and mech.damping_ratio is not None:
        problems.add(f"[mechanics] {key}", "give either it or damping_ratio, not both")
        return False
    return True


def _with_damping(
    j1: float, j2: float, k: float, lpu: float | None, zeta: float | None
) -> TwoInertia:
    """A TwoInertia with damping L given directly or from zeta = L / (2 sqrt(K Je))."""
    if lpu is None:
        je = j1 * j2 / (j1 + j2)
        lpu = 2.0 * (zeta or 0.0) * math.sqrt(k * je)
    return TwoInertia(j1, j2, k, lpu)


def _multimass(
    problems: _Problems, mech: MultiMassMechanics, drive: DriveSection | None
) -> tuple[MultiMass, TwoInertia] | None:
    """Reflect a multi-mass description to per unit; check it is a tree with one sensor.

    The steps, each recording its own problems: the inertias' names, gear
    ratios and load shares; the bases when any value is physical; the springs
    as links of a tree; every inertia joined to the motor; one sensor shaft;
    a mode that exists. Then the values are reflected to the motor and the
    equivalent two-inertia model is computed.
    """
    if not _require(problems, "mechanics", mech, ("inertia", "spring")):
        return None
    entries, springs = mech.inertia or [], mech.spring or []
    start = len(problems.lines)
    names = _inertia_names(problems, entries)
    ratios = _gear_ratios(problems, entries)
    shares = _load_shares(problems, entries)
    needs_bases = _needs_bases(entries, springs)
    bases = _bases(problems, drive, "[mechanics] in physical units") if needs_bases else None
    tree = _Tree(len(names))
    links = _spring_links(problems, springs, names, ratios, tree)
    if names and len(problems.lines) == start:
        _check_joined(problems, names, tree)
    sensors = _sensor_springs(problems, springs)
    _check_mode(problems, mech.mode, len(entries))
    if len(problems.lines) != start or (needs_bases and bases is None):
        return None
    inertias, shafts = _reflect(entries, springs, ratios, links, bases)
    mm = MultiMass(
        inertias=inertias,
        springs=shafts,
        gear_ratios=tuple(ratios),
        load_split=tuple(shares),
        sensor_spring=sensors[0],
        names=tuple(names),
        mode=mech.mode,
    )
    return _with_equivalent(problems, mm)


def _inertia_names(problems: _Problems, entries: list[InertiaEntry]) -> list[str]:
    """Each inertia's name (``#n`` when missing); unique names, one of inertia/inertia_pu."""
    names: list[str] = []
    for i, entry in enumerate(entries):
        where = f"[[mechanics.inertia]] #{i + 1}"
        if entry.name is None:
            problems.add(f"{where} name", 'missing: expected a name, e.g. "motor"')
        elif entry.name in names:
            problems.add(f"{where} name", "expected a unique name", entry.name)
        names.append(entry.name or f"#{i + 1}")
        if (entry.inertia is None) == (entry.inertia_pu is None):
            problems.add(f"{where} inertia", "expected exactly one of inertia and inertia_pu")
    return names


def _gear_ratios(problems: _Problems, entries: list[InertiaEntry]) -> list[float]:
    """Each inertia's gear ratio (1 when not given); the first one, the motor's, must be 1."""
    if entries and entries[0].gear_ratio not in (None, 1.0):
        problems.add(
            "[[mechanics.inertia]] #1 gear_ratio",
            "expected 1: the first inertia is the motor",
            entries[0].gear_ratio,
        )
    return [e.gear_ratio if e.gear_ratio is not None else 1.0 for e in entries]


def _load_shares(problems: _Problems, entries: list[InertiaEntry]) -> list[float]:
    """The load shares, adding up to 1 (within the tolerance: scaled to exactly 1)."""
    shares = [e.load_share or 0.0 for e in entries]
    if abs(sum(shares) - 1.0) > _SHARE_TOLERANCE:
        problems.add(
            "[[mechanics.inertia]] load_share",
            f"expected shares adding up to 1, got {sum(shares)!r}",
        )
        return shares
    return [share / sum(shares) for share in shares]  # the model requires a sum of exactly 1


def _needs_bases(entries: list[InertiaEntry], springs: list[SpringEntry]) -> bool:
    """True when any inertia, stiffness or damping is given in physical units."""
    return any(e.inertia is not None for e in entries) or any(
        s.stiffness is not None or s.damping is not None for s in springs
    )


class _Tree:
    """Union-find over the inertias: which ones the springs so far have joined."""

    def __init__(self, size: int) -> None:
        self.parent = list(range(size))

    def root(self, i: int) -> int:
        """The representative of ``i``'s group (path halving)."""
        parent = self.parent
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    def join(self, a: int, b: int) -> None:
        """Put ``a``'s group into ``b``'s."""
        self.parent[self.root(a)] = self.root(b)


def _spring_links(
    problems: _Problems,
    springs: list[SpringEntry],
    names: list[str],
    ratios: list[float],
    tree: _Tree,
) -> list[tuple[int, int, float]]:
    """``(a, b, gear ratio)`` of each spring that is a valid new branch of the tree."""
    index = {n: i for i, n in enumerate(names)}
    links: list[tuple[int, int, float]] = []
    for k, spring in enumerate(springs):
        link = _spring_link(problems, f"[[mechanics.spring]] #{k + 1}", spring, index, ratios, tree)
        if link is not None:
            links.append(link)
    return links


def _spring_link(
    problems: _Problems,
    where: str,
    spring: SpringEntry,
    index: dict[str, int],
    ratios: list[float],
    tree: _Tree,
) -> tuple[int, int, float] | None:
    """One spring's link: two known, different inertias not yet joined; its gear ratio."""
    if spring.between is None:
        problems.add(f"{where} between", 'missing: expected two names, e.g. ["motor", "hub"]')
        return None
    if (spring.stiffness is None) == (spring.stiffness_pu is None):
        problems.add(f"{where} stiffness", "expected exactly one of stiffness and stiffness_pu")
    if spring.damping is not None and spring.damping_pu is not None:
        problems.add(f"{where} damping", "give either damping or damping_pu, not both")
    names = list(index)
    unknown = [n for n in spring.between if n not in index]
    if unknown:
        guess = difflib.get_close_matches(unknown[0], names, n=1)
        hint = f"; did you mean '{guess[0]}'?" if guess else f"; inertias are {names}"
        problems.add(f"{where} between", f"no inertia named '{unknown[0]}'{hint}", spring.between)
        return None
    a, b = index[spring.between[0]], index[spring.between[1]]
    if a == b:
        problems.add(f"{where} between", "a spring joins two different inertias", spring.between)
        return None
    if tree.root(a) == tree.root(b):
        problems.add(
            f"{where} between",
            "closes a loop: the springs must form a chain or a tree",
            spring.between,
        )
        return None
    tree.join(a, b)
    if spring.gear_ratio is not None:
        return a, b, spring.gear_ratio
    if abs(ratios[a] - ratios[b]) <= 1e-12 * max(ratios[a], ratios[b]):
        return a, b, ratios[a]
    problems.add(
        f"{where} gear_ratio",
        f"missing: the spring joins shafts at different speeds (gear ratios "
        f"{ratios[a]:g} and {ratios[b]:g}); say which one its stiffness refers to",
    )
    return None


def _check_joined(problems: _Problems, names: list[str], tree: _Tree) -> None:
    """Every inertia is joined to the motor (the first one) through springs."""
    lonely = [names[i] for i in range(len(names)) if tree.root(i) != tree.root(0)]
    if lonely:
        problems.add(
            "[[mechanics.spring]] between",
            f"inertia '{lonely[0]}' is not joined to the motor '{names[0]}' by springs",
        )


def _sensor_springs(problems: _Problems, springs: list[SpringEntry]) -> list[int]:
    """The springs marked ``sensor = true``; exactly one is expected."""
    sensors = [k for k, s in enumerate(springs) if s.sensor]
    if len(sensors) != 1:
        problems.add(
            "[[mechanics.spring]] sensor",
            f"expected exactly one spring with sensor = true (the torque-sensor shaft), "
            f"got {len(sensors)}",
        )
    return sensors


def _check_mode(problems: _Problems, mode: int, inertias: int) -> None:
    """``mode`` names one of the ``inertias - 1`` non-rigid modes."""
    if mode > inertias - 1:
        problems.add(
            "[mechanics] mode",
            f"expected a mode number up to {inertias - 1} (non-rigid modes)",
            mode,
        )


def _reflect(
    entries: list[InertiaEntry],
    springs: list[SpringEntry],
    ratios: list[float],
    links: list[tuple[int, int, float]],
    bases: tuple[float, float] | None,
) -> tuple[tuple[float, ...], tuple[Spring, ...]]:
    """Per-unit inertias and springs, each on its shaft's bases (``w_b/GR``, ``T_b GR``).

    A physical value ``X`` on a shaft of gear ratio ``GR`` is ``w_b X / (T_b GR^2)``
    in per unit, i.e. reflected to the motor; per-unit values are taken as given.
    """
    tb, wb = bases if bases is not None else (1.0, 1.0)

    def pu(physical: float | None, per_unit: float | None, ratio: float) -> float:
        if per_unit is not None:
            return per_unit
        return wb * (physical or 0.0) / (tb * ratio**2)

    inertias = tuple(pu(e.inertia, e.inertia_pu, r) for e, r in zip(entries, ratios, strict=True))
    shafts = tuple(
        Spring(
            a, b, pu(s.stiffness, s.stiffness_pu, ratio), pu(s.damping, s.damping_pu, ratio),
            s.name or "",
        )
        for s, (a, b, ratio) in zip(springs, links, strict=True)
    )  # fmt: skip
    return inertias, shafts


def _with_equivalent(problems: _Problems, mm: MultiMass) -> tuple[MultiMass, TwoInertia] | None:
    """The multi-mass model with its equivalent two-inertia model, or None with a problem."""
    try:
        return mm, equivalent_two_inertia(mm)
    except InputError as exc:
        text = str(exc)
        if text.startswith("multimass.mode: "):
            problems.add("[mechanics] mode", text.removeprefix("multimass.mode: "))
        else:
            problems.add("[mechanics]", text)
        return None
