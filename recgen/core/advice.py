"""Failures that carry their fix as data: which drive-file field, which way, what value.

A failure has always been a sentence (``Design.failures``, the build's
failures): people read it, JSON and the sheet list it. :class:`Failure` is
still that sentence (a ``str``, so every consumer keeps working) and carries
beside it what a tool needs to act on it: the kind of check that failed, the
figure that failed (name, value, which way is better), the loop it belongs
to, and candidate :class:`Fix` es. :mod:`recgen.stages.advise` tries each candidate
on the drive file and keeps only those that improve the failing figure, so a
fix on the sheet is one that was shown to work, not a rule of thumb.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

__all__ = ["Fix", "Figure", "Failure", "advice_dicts"]


@dataclass(frozen=True)
class Fix:
    """One drive-file change: ``field`` ("section.key") moved ``direction`` to ``value``.

    ``value`` is written as the drive file takes it (a number, or a string
    with its unit such as ``"8.4 ms"``). ``figure_after`` is the failing
    figure with the change applied, once :mod:`recgen.stages.advise` has tried it.
    """

    field: str
    direction: str  # "raise" | "lower" | "set" (a choice, not a number)
    value: float | str | bool
    reason: str = ""
    figure_after: float | None = None
    #: whether ``figure_after`` reaches the failing check's limit (the fix alone suffices)
    meets_limit: bool = False
    #: what the change breaks elsewhere: the failures (and loops under the damping floor)
    #: the changed drive's full design and build show that the original did not
    side_effects: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {
            "meets_limit": self.meets_limit,
            "field": self.field,
            "direction": self.direction,
            "value": self.value,
            "reason": self.reason,
            "figure_after": self.figure_after,
            "verified": self.figure_after is not None,
            "side_effects": list(self.side_effects),
        }

    def sentence(self) -> str:
        """``set rec.output_gain = 0.44 (lower it: ...)``, the line a user types."""
        if isinstance(self.value, bool):
            value = "true" if self.value else "false"
        elif isinstance(self.value, str):
            value = f'"{self.value}"'
        else:
            value = f"{self.value:.6g}"
        why = f": {self.reason}" if self.reason else ""
        how = "" if self.direction == "set" else f"{self.direction} it"
        note = f" ({how}{why})" if how else (f" ({self.reason})" if self.reason else "")
        return f"set {self.field} = {value}{note}"


@dataclass(frozen=True)
class Figure:
    """The number that failed: ``value`` against ``limit``; ``better`` is "higher" or "lower"."""

    name: str
    value: float
    limit: float | None = None
    better: str = "higher"

    def improved(self, after: float | None) -> bool:
        """Whether ``after`` is better than this figure by more than 0.1 % (of 1 at least)."""
        if after is None:
            return False
        gain = (after - self.value) if self.better == "higher" else (self.value - after)
        return gain > 1e-3 * max(1.0, abs(self.value))

    def meets(self, value: float | None) -> bool:
        """Whether ``value`` reaches the limit (True when there is no limit)."""
        if value is None:
            return False
        if self.limit is None:
            return True
        return value >= self.limit if self.better == "higher" else value <= self.limit

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "value": self.value, "limit": self.limit, "better": self.better}


class Failure(str):
    """A failure sentence (a ``str``) with its kind, failing figure, subject and fixes."""

    kind: str
    figure: Figure | None
    subject: dict[str, Any]
    fixes: tuple[Fix, ...]
    #: what recgen.stages.advise did: None (not tried), else a sentence ("tried 4 changes ...")
    tried: str | None

    def __new__(
        cls,
        text: str,
        *,
        kind: str = "",
        figure: Figure | None = None,
        subject: dict[str, Any] | None = None,
        fixes: tuple[Fix, ...] = (),
        tried: str | None = None,
    ) -> Failure:
        self = super().__new__(cls, text)
        self.kind = kind
        self.figure = figure
        self.subject = dict(subject or {})
        self.fixes = tuple(fixes)
        self.tried = tried
        return self

    def with_fixes(self, fixes: tuple[Fix, ...], tried: str | None) -> Failure:
        """The same failure with the fixes :mod:`recgen.stages.advise` kept (best first)."""
        return Failure(
            str(self),
            kind=self.kind,
            figure=self.figure,
            subject=self.subject,
            fixes=fixes,
            tried=tried,
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "failure": str(self),
            "kind": self.kind,
            "subject": dict(self.subject),
            "figure": None if self.figure is None else self.figure.to_dict(),
            "fixes": [f.to_dict() for f in self.fixes],
            "tried": self.tried,
        }

    def __reduce__(self) -> tuple[Callable[..., Failure], tuple[object, ...]]:
        return (_rebuild, (str(self), self.kind, self.figure, self.subject, self.fixes, self.tried))


def _rebuild(
    text: str,
    kind: str,
    figure: Figure | None,
    subject: dict[str, Any],
    fixes: tuple[Fix, ...],
    tried: str | None,
) -> Failure:
    return Failure(text, kind=kind, figure=figure, subject=subject, fixes=fixes, tried=tried)


def advice_dicts(failures: Iterable[str]) -> list[dict[str, Any]]:
    """The ``advice`` list of design.json / build.json: every failure that carries data."""
    return [f.to_dict() for f in failures if isinstance(f, Failure) and f.kind]
