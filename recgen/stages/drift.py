"""Compare a committed firmware folder with what recgen generates now (``recgen check``).

CI keeps the generated C under version control; when the drive file, the
templates or recgen change, the committed folder drifts from what the
drive file now says. :func:`check_folder` regenerates the folder in memory
(same variants, same ``--test-vectors`` choice, read from the committed
manifests) and reports which files differ (with the changed lines), which
coefficients changed and each filter's old and new CRC-32.

Which files count: those the regenerated folder holds and those the
committed manifests list. Anything else in the folder (a CMakeLists.txt, a
README) is the user's and is listed as ignored, not as drift.
"""

from __future__ import annotations

import difflib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from recgen.core.errors import InputError
from recgen.core.formats import format_of
from recgen.fixedpoint.formats import SECTION_WORDS, table_crc32

if TYPE_CHECKING:
    from recgen.core.drive import Drive
from recgen.core.names import CMSIS_VARIANTS, MANIFEST
from recgen.core.names import VARIANTS as _OWN_VARIANTS
from recgen.manifest import manifest_problem
from recgen.pipeline import generate_files

#: A manifest, a filter entry or a report item, as JSON reads it.
JsonObject = dict[str, Any]

#: Every variant folder check compares: recgen's own, then the CMSIS-DSP ones (recgen.cmsis).
_VARIANTS = _OWN_VARIANTS + CMSIS_VARIANTS

__all__ = ["Drift", "check_folder", "committed_layout", "MAX_DIFF_LINES"]

#: Changed lines shown per file (the rest is counted).
MAX_DIFF_LINES = 40


@dataclass
class Drift:
    """What ``recgen check`` found: empty lists mean identical."""

    drive: str
    directory: str
    variants: tuple[str, ...]
    files: list[JsonObject] = field(default_factory=list)
    coefficients: list[JsonObject] = field(default_factory=list)
    crc: list[JsonObject] = field(default_factory=list)
    ignored: list[str] = field(default_factory=list)

    @property
    def identical(self) -> bool:
        return not self.files

    def to_dict(self) -> JsonObject:
        return {
            "command": "check",
            "identical": self.identical,
            "drive": self.drive,
            "directory": self.directory,
            "variants": list(self.variants),
            "files": self.files,
            "coefficients": self.coefficients,
            "crc": self.crc,
            "ignored": self.ignored,
        }


def _read_manifest(path: Path) -> JsonObject:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(
            f"{path} cannot be read as JSON ({exc}): regenerate the folder with 'recgen generate'"
        ) from None
    if not isinstance(data, dict) or data.get("variant") not in _VARIANTS:
        raise InputError(
            f"{path} names no variant (f64, f32, q31, q15, cmsis_*): "
            "pass a folder written by recgen generate"
        )
    if data["variant"] in CMSIS_VARIANTS:  # no Implementation to read: files and words only
        return data
    # the shape verify relies on too (an older recgen's folder is drift, not bad input)
    problem = manifest_problem(path.parent, data, versions=False)
    if problem is not None:
        raise InputError(f"{path}: {problem}: regenerate the folder with 'recgen generate'")
    return data


def committed_layout(folder: Path) -> tuple[dict[str, JsonObject], bool]:
    """{prefix ("" or "<variant>/"): manifest} of the committed folder, and the layout.

    The second value is True for the one-variant (flat) layout. Raises
    InputError for a folder that is missing or holds no recgen manifest.
    """
    if not folder.is_dir():
        raise InputError(f"{folder} is not a folder: pass the committed firmware folder")
    flat = folder / MANIFEST
    if flat.is_file():
        return {"": _read_manifest(flat)}, True
    found: dict[str, JsonObject] = {}
    for v in _VARIANTS:
        m = folder / v / MANIFEST
        if m.is_file():
            found[f"{v}/"] = _read_manifest(m)
    if not found:
        raise InputError(
            f"{folder} holds no {MANIFEST} (nor do its f64/f32/q31/q15 sub-folders): "
            "pass a folder written by recgen generate"
        )
    for prefix, manifest in found.items():
        if manifest["variant"] != prefix[:-1]:
            raise InputError(
                f"{folder / prefix / MANIFEST} says variant {manifest['variant']!r}: the "
                "sub-folder name and the manifest must agree; regenerate the folder with "
                "'recgen generate'"
            )
    return found, False


def _words(impl: JsonObject) -> dict[str, object]:
    """Stored coefficient words of one Implementation dict, by ``section.name``."""
    out: dict[str, object] = {}
    for k, sec in enumerate(impl.get("sections") or []):
        for i, b in enumerate(sec.get("b") or []):
            out[f"s{k}.b{i}"] = b
        for i, a in enumerate(sec.get("a") or []):
            out[f"s{k}.a{i + 1}"] = a
        if sec.get("shift") is not None:
            out[f"s{k}.shift"] = sec["shift"]
    for key in ("output_gain", "output_shift", "clamp_word"):
        if impl.get(key) is not None:
            out[f"out.{key}"] = impl[key]
    return out


def _cmsis_words(entry: JsonObject) -> dict[str, object]:
    """A CMSIS folder's filter words by ``s<k>.<name>`` (q15: ``pad`` is the 0 after b0)."""
    c = entry.get("cmsis")
    if not isinstance(c, dict) or not isinstance(c.get("coefficients"), list):
        return {}
    words, stages = c["coefficients"], c.get("num_stages")
    if not isinstance(stages, int) or stages < 1 or len(words) % stages:
        return {"cmsis.coefficients": words}
    per = len(words) // stages
    names = ("b0", "pad", "b1", "b2", "a1", "a2") if per == 6 else ("b0", "b1", "b2", "a1", "a2")
    out: dict[str, object] = {"cmsis.post_shift": c.get("post_shift")}
    for i, w in enumerate(words):
        out[f"s{i // per}.{names[i % per] if per in (5, 6) else i % per}"] = w
    return out


def _filters(manifest: JsonObject) -> dict[str, JsonObject]:
    return {
        f["name"]: f
        for f in manifest.get("filters") or []
        if isinstance(f, dict) and isinstance(f.get("name"), str)
    }


#: ``static const <type> <prefix>_coeff[N] = {``: where the generated table starts.
_TABLE_START = re.compile(r"^static const \w+ \w+_coeff\[\d+\] = \{$")
_TABLE_ROW = re.compile(r"^\s+(.+?),\s*/\*")


def _table(text: str | None) -> list[tuple[int, str]] | None:
    """(1-based line, literal) of each word of the C's coefficient table; None if none found."""
    if text is None:
        return None
    lines = text.splitlines()
    start = next((i for i, line in enumerate(lines) if _TABLE_START.match(line)), None)
    if start is None:
        return None
    rows: list[tuple[int, str]] = []
    for i in range(start + 1, len(lines)):
        if lines[i].startswith("};"):
            return rows
        m = _TABLE_ROW.match(lines[i])
        if m is None:
            return None
        rows.append((i + 1, m.group(1).strip()))
    return None


def _word(literal: str, variant: str) -> int | float | str:
    """The number a table literal holds (the text itself when it is not one recgen writes)."""
    try:
        if format_of(variant).arithmetic == "df1":  # recgen's integer table
            return -(2**31) if literal == "(-2147483647 - 1)" else int(literal)
        return float.fromhex(literal.removesuffix("f"))
    except ValueError:
        return literal


def _slot(index: int, count: int, variant: str) -> tuple[str, str]:
    """(section, name) of table word ``index`` in a table of ``count`` words."""
    fixed = format_of(variant).arithmetic == "df1"
    n_sections = (count - format_of(variant).output_words) // SECTION_WORDS
    if index < SECTION_WORDS * n_sections:
        k, j = divmod(index, SECTION_WORDS)
        return f"s{k}", ("b0", "b1", "b2", "a1", "a2", "shift" if fixed else "dc_gain")[j]
    return "out", ("output_gain", "output_shift")[index - SECTION_WORDS * n_sections]


def _table_crc(words: list[int | float | str], variant: str) -> int | None:
    """CRC-32 the C's ``<prefix>_coeff_crc32()`` computes over these words (None: unreadable)."""
    numbers = [w for w in words if not isinstance(w, str)]
    if len(numbers) != len(words):
        return None
    out_words = format_of(variant).output_words
    n_sections = (len(words) - out_words) // SECTION_WORDS
    if n_sections * SECTION_WORDS + out_words != len(words) or not n_sections:
        return None
    try:
        return table_crc32(variant, n_sections, numbers)
    except (ValueError, OverflowError, ArithmeticError):
        return None


def _compare_tables(
    variant: str, name: str, path: str, old_text: str | None, new_text: str, drift: Drift
) -> tuple[set[tuple[str, str]], int | None] | None:
    """Each changed word of one filter's C table (file, line, old, new) and the old table's CRC.

    Returns the (section, name) slots compared and the committed table's CRC, or None
    when either table cannot be read (then the manifests' words are compared instead).
    """
    old_rows, new_rows = _table(old_text), _table(new_text)
    if old_rows is None or new_rows is None:
        return None
    old_words = [_word(lit, variant) for _, lit in old_rows]
    new_words = [_word(lit, variant) for _, lit in new_rows]
    slots = set()
    for i in range(max(len(old_words), len(new_words))):
        size = len(old_words) if i < len(old_words) else len(new_words)
        section, coeff = _slot(i, size, variant)
        slots.add((section, coeff))
        o = old_words[i] if i < len(old_words) else None
        n = new_words[i] if i < len(new_words) else None
        if o != n or type(o) is not type(n):
            drift.coefficients.append(
                {
                    "filter": name,
                    "variant": variant,
                    "file": path,
                    "line": old_rows[i][0] if i < len(old_rows) else None,
                    "section": section,
                    "name": coeff,
                    "old": o,
                    "new": n,
                }
            )
    return slots, _table_crc(old_words, variant)


def _compare_manifests(
    variant: str,
    old: JsonObject,
    new: JsonObject,
    drift: Drift,
    texts: dict[str, tuple[str | None, str]] | None = None,
    prefix: str = "",
) -> None:
    """CRCs and coefficient words, filter by filter.

    ``texts`` ({source file: (committed text, regenerated text)}): the C tables are
    compared word by word, so an edited word in a committed ``.c`` shows even when its
    manifest was left alone; the CRC ``old`` is then what the committed table computes.
    """
    of, nf = _filters(old), _filters(new)
    for name in sorted(set(of) | set(nf)):
        o, n = of.get(name, {}), nf.get(name, {})
        source = n.get("source") or o.get("source")
        found = None
        if texts and isinstance(source, str) and source in texts:
            found = _compare_tables(variant, name, f"{prefix}{source}", *texts[source], drift)
        slots, table_crc = found if found else (set(), None)
        old_crc = table_crc if table_crc is not None else o.get("crc32")
        if old_crc != n.get("crc32") or o.get("crc32") != n.get("crc32"):
            drift.crc.append(
                {
                    "filter": name,
                    "variant": variant,
                    "old": _hex(old_crc),
                    "new": _hex(n.get("crc32")),
                    "manifest": _hex(o.get("crc32")),
                }
            )
        ow = _words(o.get("implementation") or {}) | _cmsis_words(o)
        nw = _words(n.get("implementation") or {}) | _cmsis_words(n)
        for key in sorted(set(ow) | set(nw)):
            section, _, coeff = key.partition(".")
            if (section, coeff) in slots:  # the C-table comparison looked at it
                continue
            if ow.get(key) != nw.get(key):
                drift.coefficients.append(
                    {
                        "filter": name,
                        "variant": variant,
                        "file": f"{prefix}{MANIFEST}",
                        "line": None,
                        "section": section,
                        "name": coeff,
                        "old": ow.get(key),
                        "new": nw.get(key),
                    }
                )


def _hex(crc: object) -> str | None:
    return f"0x{crc:08X}" if isinstance(crc, int) else None


def _diff(path: str, old: str, new: str) -> tuple[list[str], int]:
    lines = list(
        difflib.unified_diff(
            old.splitlines(),
            new.splitlines(),
            f"committed/{path}",
            f"regenerated/{path}",
            lineterm="",
            n=0,
        )
    )
    changed = sum(1 for x in lines if x[:1] in "+-" and not x.startswith(("+++", "---")))
    return lines[:MAX_DIFF_LINES], changed


def check_folder(drive: Drive, folder: str | Path) -> Drift:
    """Regenerate ``drive`` as the committed ``folder`` was generated and compare."""
    folder = Path(folder)
    committed, flat = committed_layout(folder)
    variants: tuple[str, ...]
    if flat:
        variants = (str(committed[""]["variant"]),)
    else:
        variants = tuple(v for v in _VARIANTS if f"{v}/" in committed)
    test_vectors = any("test_vectors.c" in (m.get("files") or {}) for m in committed.values())
    fresh = generate_files(drive, variants, test_vectors=test_vectors)
    listed = {
        f"{prefix}{name}" for prefix, m in committed.items() for name in (m.get("files") or {})
    }
    listed |= {f"{prefix}{MANIFEST}" for prefix in committed}
    drift = Drift(drive.name, str(folder), variants)
    for name in sorted(set(fresh) | listed):
        path = folder / name
        if name not in fresh:
            status = "removed" if path.exists() else None
            if status:
                drift.files.append(
                    {"path": name, "status": "removed", "changed_lines": 0, "diff": []}
                )
            continue
        if not path.is_file():
            drift.files.append({"path": name, "status": "missing", "changed_lines": 0, "diff": []})
            continue
        try:
            old = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            old = None
        if old != fresh[name]:
            lines, changed = _diff(name, old or "", fresh[name])
            drift.files.append(
                {"path": name, "status": "changed", "changed_lines": changed, "diff": lines}
            )
    for prefix, m in committed.items():
        new = json.loads(fresh[f"{prefix}{MANIFEST}"])
        texts = {}
        for f in new.get("filters") or []:
            src = f.get("source") if isinstance(f, dict) else None
            if isinstance(src, str) and f"{prefix}{src}" in fresh:
                texts[src] = (_read_text(folder / f"{prefix}{src}"), fresh[f"{prefix}{src}"])
        _compare_manifests(m["variant"], m, new, drift, texts, prefix)
    known = set(fresh) | listed
    drift.ignored = sorted(
        p.relative_to(folder).as_posix()
        for p in folder.rglob("*")
        if p.is_file() and p.relative_to(folder).as_posix() not in known
    )
    return drift


def _read_text(path: Path) -> str | None:
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None


def to_text(drift: Drift) -> str:
    """The human report: verdict, then files, CRCs and coefficients that changed."""
    if drift.identical:
        return (
            f"recgen check: {drift.directory} is identical to what drive {drift.drive} generates "
            f"({', '.join(drift.variants)})\n"
        )
    out = [
        f"recgen check: DRIFT: {drift.directory} differs from what drive {drift.drive} generates"
    ]
    for f in drift.files:
        extra = f", {f['changed_lines']} lines" if f["status"] == "changed" else ""
        out.append(f"  {f['status']}: {f['path']}{extra}")
    for c in drift.crc:
        out.append(f"  CRC-32 {c['filter']} [{c['variant']}]: committed {c['old']}, now {c['new']}")
    for c in drift.coefficients:
        where = f" ({c['file']}:{c['line']})" if c.get("line") else ""
        out.append(
            f"  coefficient {c['filter']} [{c['variant']}] {c['section']}.{c['name']}{where}: "
            f"{c['old']} -> {c['new']}"
        )
    for f in drift.files:
        out.extend(f"    {line}" for line in f["diff"])
    out.append(
        "  fix: regenerate the folder with 'recgen generate' and commit it, or revert the change"
    )
    return "\n".join(out) + "\n"
