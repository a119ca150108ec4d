"""docs/config.md and docs/commands.md against the code they describe.

The keys come from the pydantic models ``recgen.config.parse_config``
validates against, the options from the sub-parsers the commands register:
nothing is listed by hand here, so a key or option added to the code and not
to the docs (or documented and not accepted) fails a test.
"""

from __future__ import annotations

import argparse
import importlib
import math
import re
import tomllib
from pathlib import Path

import pytest
from pydantic import BaseModel

from recgen import config
from recgen.cli import COMMANDS
from recgen.config.problems import _nested_model
from recgen.core.drive import NOTCH_PRESETS, PRESET_FREQUENCY_FACTOR

ROOT = Path(__file__).resolve().parents[2]
CONFIG_MD = ROOT / "docs" / "config.md"
COMMANDS_MD = ROOT / "docs" / "commands.md"

_FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.M | re.S)
_HEADING = re.compile(r"^(#{1,6}) (.+)$")


# --------------------------------------------------------------------------- markdown


def _blocks(text: str, lang: str) -> list[str]:
    """Bodies of the fenced code blocks of language ``lang``."""
    return [body for tag, body in _FENCE.findall(text) if tag == lang]


def _parts(text: str) -> list[tuple[str, list[str]]]:
    """(heading, body lines) per heading; fenced blocks stay in the body, never split it."""
    parts: list[tuple[str, list[str]]] = [("", [])]
    fenced = False
    for line in text.splitlines():
        if line.startswith("```"):
            fenced = not fenced
        match = None if fenced else _HEADING.match(line)
        if match:
            parts.append((match.group(2).strip(), []))
        else:
            parts[-1][1].append(line)
    return parts


def _tables(lines: list[str]) -> list[list[list[str]]]:
    """Markdown tables in ``lines``: rows of stripped cells, header first, rule dropped."""
    tables, current = [], []
    for line in [*lines, ""]:
        if line.startswith("|"):
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
            if not all(re.fullmatch(r":?-+:?", c) for c in cells):
                current.append(cells)
        elif current:
            tables.append(current)
            current = []
    return tables


def _first_code(cell: str) -> str | None:
    """The first ``code`` span of a cell."""
    match = re.search(r"`([^`]+)`", cell)
    return match.group(1) if match else None


@pytest.mark.parametrize("doc", [CONFIG_MD, COMMANDS_MD], ids=lambda p: p.name)
def test_tables_have_as_many_cells_as_headers(doc):
    """An unescaped '|' inside a cell would shift a GFM table's columns."""
    for heading, lines in _parts(doc.read_text(encoding="utf-8")):
        for table in _tables(lines):
            for row in table[1:]:
                assert len(row) == len(table[0]), f"{doc.name}, {heading}: {row}"


# --------------------------------------------------------------------------- config.md


def _models() -> dict[str, type[BaseModel]]:
    """Key-table id -> the model parse_config validates that table with.

    Ids: ``[drive]``, ``[mechanics] physical`` (one per mechanics form),
    ``[[mechanics.inertia]]`` (tables nested in a section).
    """
    tops: list[tuple[str, str, type[BaseModel]]] = [
        (f"[{name}]", name, model) for name, model in config.SECTION_MODELS.items()
    ]
    tops += [
        (f"[mechanics] {form}", "mechanics", model)
        for form, model in config.MECHANICS_FORMS.items()
    ]
    out: dict[str, type[BaseModel]] = {}
    for ident, section, model in tops:
        out[ident] = model
        for key, field in model.model_fields.items():
            nested = _nested_model(field.annotation)
            if nested is not None:
                out[f"[[{section}.{key}]]"] = nested
    return out


def _doc_key_tables() -> dict[str, list[list[str]]]:
    """Key-table id -> rows (after the header) of the tables headed ``| key |`` in config.md."""
    found: dict[str, list[list[str]]] = {}
    for heading, lines in _parts(CONFIG_MD.read_text(encoding="utf-8")):
        tables = [t for t in _tables(lines) if t[0][0] == "key"]
        if not tables:
            continue
        ident = _first_code(heading)
        assert ident is not None, f"key table under a heading without a `[section]`: {heading}"
        form = re.search(r"`\[mechanics\]`, ([a-z-]+) form\b", heading)
        if form:
            ident = f"[mechanics] {form.group(1)}"
        assert ident not in found, f"two headings document {ident}"
        found[ident] = [row for t in tables for row in t[1:]]
    return found


def _doc_keys() -> dict[str, set[str]]:
    return {
        ident: {_first_code(row[0]) or row[0] for row in rows}
        for ident, rows in _doc_key_tables().items()
    }


def test_every_section_of_the_schema_has_a_key_table():
    models, docs = _models(), _doc_keys()
    assert set(docs) == set(models), (
        f"undocumented: {sorted(set(models) - set(docs))}; "
        f"documented but not in the schema: {sorted(set(docs) - set(models))}"
    )
    assert {f"[{s}]" for s in config.SECTIONS} <= set(models) | {"[mechanics]"}


@pytest.mark.parametrize("ident", sorted(_models()))
def test_documented_keys_are_exactly_the_accepted_keys(ident):
    accepted = set(_models()[ident].model_fields)
    documented = _doc_keys().get(ident, set())
    assert documented == accepted, (
        f"{ident}: accepted but undocumented {sorted(accepted - documented)}; "
        f"documented but refused {sorted(documented - accepted)}"
    )


def _default_cell(cell: str) -> object:
    """A documented default as a value: 0.25, "auto", `1 ms` -> 0.001; None if prose."""
    text = cell.strip("`").strip()
    if re.fullmatch(r"[+-]?\d+(\.\d*)?(e[+-]?\d+)?", text):
        return float(text)
    if re.fullmatch(r'"[a-z_]+"', text):
        return text.strip('"')
    match = re.fullmatch(r"(\d+(?:\.\d*)?) ms", text)
    if match:
        return float(match.group(1)) * 1e-3
    return None


def _complete_blocks() -> list[str]:
    """```toml blocks that are whole drive files: the first key line is ``[drive]``."""
    out = []
    for body in _blocks(CONFIG_MD.read_text(encoding="utf-8"), "toml"):
        lines = [ln.strip() for ln in body.splitlines()]
        first = next((ln for ln in lines if ln and not ln.startswith("#")), "")
        if first == "[drive]":
            out.append(body)
    return out


def test_documented_defaults_are_the_ones_applied():
    """Defaults of [rec], [notch], [torque_regulator] in the tables = what parse_config fills in."""
    minimal = next(b for b in _complete_blocks() if "[rec]" not in b and "[notch]" not in b)
    drive = config.parse_config(minimal, "docs/config.md")
    assert drive.notch.preset == "hard"  # documented: a missing [notch] is the hard preset
    applied = {
        "[rec]": drive.rec,
        "[notch]": drive.notch,
        "[torque_regulator]": drive.torque_regulator,
    }
    tables = _doc_key_tables()
    checked = 0
    for ident, spec in applied.items():
        for row in tables[ident]:
            key, default = _first_code(row[0]), _default_cell(row[2])
            if default is None or not hasattr(spec, key):
                continue
            value = getattr(spec, key)
            if key == "ltr_q" and default == "auto":
                assert value is None, "ltr_q absent should mean automatic"
            elif isinstance(default, float):
                assert value == pytest.approx(default, rel=1e-12), f"{ident} {key}"
            else:
                assert value == default, f"{ident} {key}"
            checked += 1
    assert checked >= 12


def test_notch_presets_and_preset_frequency_match_the_code():
    text = CONFIG_MD.read_text(encoding="utf-8")
    presets = {}
    for _, lines in _parts(text):
        for table in _tables(lines):
            if table[0][:3] == ["preset", "zn", "z0"]:
                for row in table[1:]:
                    name = _first_code(row[0])
                    presets[name] = (float(row[1]), float(row[2]))
                    zn, z0 = presets[name]
                    depth = 20.0 * math.log10(zn / z0) if zn > 0 else -math.inf
                    shown = row[3].replace(" dB", "")
                    if math.isinf(depth):
                        assert shown == "-inf"
                    else:
                        assert float(shown) == pytest.approx(depth, abs=0.05)
    assert presets == NOTCH_PRESETS
    assert f"{PRESET_FREQUENCY_FACTOR} x the resonance" in text
    assert f"{config.MAX_DELAY_S:g} s" in text


# --------------------------------------------------------------------------- TOML examples


def _form(raw: dict) -> str:
    return config.mechanics_form(raw.get("mechanics", {}))


def test_complete_examples_parse_one_per_mechanics_form():
    blocks = _complete_blocks()
    forms = []
    for i, body in enumerate(blocks):
        config.parse_config(body, f"docs/config.md toml block {i + 1}")
        forms.append(_form(tomllib.loads(body)))
    assert sorted(forms) == sorted(config.MECHANICS_FORMS), forms


def _example(form: str):
    """(raw TOML, Drive) of the complete example in ``form``."""
    for body in _complete_blocks():
        raw = tomllib.loads(body)
        if _form(raw) == form:
            return raw, config.parse_config(body, "docs/config.md")
    raise AssertionError(f"no complete example in the {form} form")


def test_physical_example_is_the_thesis_lab_drive():
    """Thesis ch. 5: J_pu 0.297 s, w0 292 rad/s, wz 245 rad/s (3 significant figures)."""
    _, drive = _example("physical")
    m = drive.mechanics
    assert m.total_inertia == pytest.approx(0.297, rel=2e-3)
    assert m.resonance == pytest.approx(292.0, rel=2e-3)
    assert m.antiresonance == pytest.approx(245.0, rel=2e-3)


def test_per_unit_example_is_the_lab_drive_in_per_unit():
    _, drive = _example("per-unit")
    m = drive.mechanics
    assert m.resonance == pytest.approx(292.0, rel=2e-3)
    assert m.antiresonance == pytest.approx(245.0, rel=2e-3)
    assert m.damping_ratio == pytest.approx(0.001, rel=0.05)  # thesis: "about 0.001"


def test_statistics_example_is_the_mill_stand():
    """Thesis table 11-2: J2/J1 1.74, J2/JT 0.63 (rounded) from 114, 69 rad/s and 0.71 s."""
    _, drive = _example("statistics")
    m = drive.mechanics
    assert m.resonance == pytest.approx(114.0, rel=1e-12)
    assert m.load_inertia / m.motor_inertia == pytest.approx(1.74, rel=0.01)
    assert m.ripple_gain == pytest.approx(0.63, rel=0.01)


def test_multimass_example_reflects_by_one_over_gr_squared():
    """Two inertias across a gear: the equivalent model is the hand-reflected one, exactly."""
    raw, drive = _example("multi-mass")
    factor = {"kg*m^2": 1.0, "N*m/rad": 1.0, "N*m*s/rad": 1.0, "kN*m": 1e3, "rpm": math.pi / 30}

    def si(text: str) -> float:
        number, unit = text.split()
        return float(number) * factor[unit]

    tb, wb = si(raw["drive"]["torque_base"]), si(raw["drive"]["speed_base"])
    (motor, load), (spring,) = raw["mechanics"]["inertia"], raw["mechanics"]["spring"]
    gr_load, gr_spring = load["gear_ratio"], spring["gear_ratio"]
    j1 = wb * si(motor["inertia"]) / tb
    j2 = wb * si(load["inertia"]) / (tb * gr_load**2)
    k = wb * si(spring["stiffness"]) / (tb * gr_spring**2)
    m = drive.mechanics
    assert m.motor_inertia == pytest.approx(j1, rel=1e-9)
    assert m.load_inertia == pytest.approx(j2, rel=1e-9)
    assert m.stiffness == pytest.approx(k, rel=1e-9)
    assert m.resonance == pytest.approx(math.sqrt(k * (j1 + j2) / (j1 * j2)), rel=1e-9)
    # the numbers quoted in the text above the block
    assert f"w0 {m.resonance:.1f} rad/s" in CONFIG_MD.read_text(encoding="utf-8")


def test_partial_examples_use_known_sections_and_valid_values():
    """Snippets (not starting with [drive]) are TOML whose tables pass their section's model."""
    complete = _complete_blocks()
    partial = [
        b for b in _blocks(CONFIG_MD.read_text(encoding="utf-8"), "toml") if b not in complete
    ]
    assert partial
    for body in partial:
        raw = tomllib.loads(body)
        assert raw, body
        for section, table in raw.items():
            assert section in config.SECTIONS, f"unknown section [{section}] in {body!r}"
            if section == "mechanics":
                model = config.MECHANICS_FORMS[config.mechanics_form(table)]
            else:
                model = config.SECTION_MODELS[section]
            model.model_validate(table)


# --------------------------------------------------------------------------- commands.md


def _parsers() -> dict[str, argparse.ArgumentParser]:
    """The sub-parser of every command, as each command registers it."""
    sub = argparse.ArgumentParser(prog="recgen").add_subparsers()
    for name in COMMANDS:
        importlib.import_module(f"recgen.commands.{name.replace('-', '_')}").register(sub)
    return dict(sub.choices)


def _command_sections() -> dict[str, str]:
    """Command -> text of its ``## `recgen <command>``` section in commands.md."""
    out = {}
    for heading, lines in _parts(COMMANDS_MD.read_text(encoding="utf-8")):
        match = re.fullmatch(r"`recgen ([a-z-]+)`", heading)
        if match:
            out[match.group(1)] = "\n".join(lines)
    return out


def _has_token(text: str, token: str) -> bool:
    return re.search(rf"(?<![\w-]){re.escape(token)}(?![\w-])", text) is not None


def _option_rows(command: str) -> list[list[str]]:
    """Rows (after the header) of the ``| option |`` table in a command's section."""
    for heading, lines in _parts(COMMANDS_MD.read_text(encoding="utf-8")):
        if heading == f"`recgen {command}`":
            tables = [t for t in _tables(lines) if t[0][0] == "option"]
            assert tables, f"recgen {command}: no option table"
            return [row for t in tables for row in t[1:]]
    raise AssertionError(f"recgen {command}: no section")


def test_every_command_has_a_section():
    assert set(_command_sections()) == set(COMMANDS)


@pytest.mark.parametrize("command", COMMANDS)
def test_every_option_of_a_command_is_documented(command):
    """Each option (and metavar, and choice) is in its command's option table; the usage too."""
    rows = _option_rows(command)
    usage = _command_sections()[command]
    for action in _parsers()[command]._actions:
        if isinstance(action, argparse._HelpAction):
            continue  # -h/--help: documented once, at the top
        names = action.option_strings or [action.metavar or action.dest]
        row = next((r for r in rows if _has_token(r[0], names[0])), None)
        assert row is not None, f"recgen {command}: {names[0]} not in the option table"
        for name in names:
            assert _has_token(row[0], name), f"recgen {command}: {name} not documented"
            assert _has_token(usage, name), f"recgen {command}: {name} not in the usage line"
        if action.option_strings and action.metavar:
            assert _has_token(row[0], action.metavar), f"recgen {command}: {action.metavar}"
        for choice in action.choices or ():
            assert _has_token(" ".join(row), str(choice)), f"recgen {command}: {choice}"


@pytest.mark.parametrize("command", COMMANDS)
def test_every_documented_option_exists(command):
    """Options named in a command's option table are options of that command."""
    known = set()
    for action in _parsers()[command]._actions:
        known.update(action.option_strings)
        if not action.option_strings:
            known.add(action.metavar or action.dest)
    for row in _option_rows(command):
        for span in re.findall(r"`([^`]+)`", row[0]):
            name = span.split()[0]
            assert name in known, f"recgen {command}: documented {name} is not an option"


def test_exit_statuses_are_the_cli_ones():
    from recgen.core.errors import EXIT_DESIGN, EXIT_INPUT, EXIT_OK

    text = COMMANDS_MD.read_text(encoding="utf-8")
    rows = {
        row[0]: row[1]
        for heading, lines in _parts(text)
        if heading == "Exit statuses"
        for table in _tables(lines)
        for row in table[1:]
    }
    assert rows[str(EXIT_OK)].startswith("done")
    assert rows[str(EXIT_DESIGN)].startswith("the design")
    assert rows[str(EXIT_INPUT)].startswith("bad input")


#: Where a path cited in prose must exist: the pages, the package's and the tests'
#: docstrings and comments, the benchmarks, the templates, the CI script.
_CITING = (
    "README.md",
    "pyproject.toml",
    ".ci/run",
    "docs/*.md",
    "recgen/**/*.py",
    "templates/*",
    "benchmarks/*",
    "tests/**/*.py",
)
_CITED = re.compile(
    r"(?<![\w/.])((?:tests|recgen|benchmarks|templates|c_runtime|docs)/[\w/.-]+"
    r"\.(?:py|md|j2|h|c|toml))\b"
)
#: Cited on purpose though absent: the layout test's fake strays, the installed data folder.
_NOT_IN_THE_TREE = {"tests/test_layout.py", "tests/commands/test_inspect.py"}


def test_every_path_cited_in_prose_exists():
    """A moved module or test leaves no stale path to it behind in the docs, docstrings or
    comments (the mirrored tests/ layout moved 101 files)."""
    missing = []
    for pattern in _CITING:
        for path in sorted(ROOT.glob(pattern)):
            rel = path.relative_to(ROOT).as_posix()
            if not path.is_file() or rel in _NOT_IN_THE_TREE:
                continue
            for m in _CITED.finditer(path.read_text(encoding="utf-8", errors="replace")):
                if not (ROOT / m.group(1)).exists():
                    missing.append(f"{rel}: {m.group(1)}")
    assert missing == [], "\n".join(missing)
