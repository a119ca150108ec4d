"""The names every stage shares: filter roles, number-format variants, C identifier rules.

This is the ground floor of the package (it imports only :mod:`recgen.core.errors`
and the number-format registry, :mod:`recgen.core.formats`): the config checks a
drive name against the same rules the code generator applies to a C prefix,
and every stage iterates the same roles and variants, so each is defined once, here.
"""

from __future__ import annotations

import re

from recgen.core.errors import InputError
from recgen.core.formats import CMSIS_FORMATS, OWN_FORMATS

__all__ = [
    "ROLES",
    "VARIANTS",
    "CMSIS_VARIANTS",
    "MAX_NAME_LENGTH",
    "MAX_DRIVE_NAME_LENGTH",
    "RUNTIME_ABI",
    "MANIFEST",
    "c_identifier_problem",
    "check_c_identifier",
    "drive_name_problem",
]

#: Filters emitted per drive, in file order: C prefix ``<drive>_<role>``.
ROLES = ("rec", "notch")
#: Number formats a filter is emitted in, in canonical order (the registry's own formats).
VARIANTS = tuple(f.name for f in OWN_FORMATS)
#: Coefficients for CMSIS-DSP's own biquad kernels (recgen.cmsis): opt-in, not part of "all".
CMSIS_VARIANTS = tuple(f.name for f in CMSIS_FORMATS)
#: Must equal RECGEN_RUNTIME_ABI in c_runtime/recgen_runtime.h (checked by the C with #error);
#: part of every coefficient table's CRC header word.
RUNTIME_ABI = 5
#: The file that marks a folder as recgen output: a variant folder's record
#: (:mod:`recgen.manifest`), or the file list of a simulate, prbs or sweep folder.
MANIFEST = "manifest.json"
#: Longest C prefix of generated symbols (``<drive>_<role>``; :func:`check_c_identifier`).
MAX_NAME_LENGTH = 40
#: Longest drive name: ``<drive>_<role>`` must fit in :data:`MAX_NAME_LENGTH`.
MAX_DRIVE_NAME_LENGTH = MAX_NAME_LENGTH - 1 - max(len(role) for role in ROLES)

_C_KEYWORDS = frozenset(
    """auto break case char const continue default do double else enum extern float for
    goto if inline int long register restrict return short signed sizeof static struct
    switch typedef union unsigned void volatile while alignas alignof bool constexpr false
    nullptr static_assert thread_local true typeof typeof_unqual main""".split()
)
_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def c_identifier_problem(
    name: object, max_length: int = MAX_NAME_LENGTH, letter_first: bool = False
) -> str | None:
    """Say why ``name`` cannot prefix C symbols, or return None when it can.

    ``letter_first`` words the rule for names that must not start with '_'
    (drive names: C reserves file-scope identifiers that start with '_').
    """
    if not isinstance(name, str):
        return 'expected a name in quotes (a C identifier such as "lab_15hp")'
    if not name:
        return 'expected a non-empty C identifier such as "lab_15hp"'
    if len(name) > max_length:
        return f"expected at most {max_length} characters, got {len(name)}"
    if not _IDENTIFIER.match(name):
        first = "a letter" if letter_first else "a letter or '_'"
        return (
            f"expected a C identifier: {first} first, then letters, digits "
            "or '_' (e.g. \"lab_15hp\")"
        )
    if name in _C_KEYWORDS:
        return "is a C keyword (or main); choose another name"
    if name.startswith("_") and name[1:2].isupper():
        return "is reserved in C ('_' followed by a capital); choose another name"
    if "__" in name:
        return "must not contain '__' (reserved in C and C++); choose another name"
    if name.lower().startswith("recgen"):
        return "must not start with 'recgen' (the C runtime's own prefix)"
    return None


def drive_name_problem(name: object) -> str | None:
    """Say why ``name`` cannot be a drive name, or None: it prefixes every generated symbol.

    Beyond :func:`c_identifier_problem`, the names derived from it must be
    valid too: ``<name>_<role>`` (``lab_15hp_notch``, at most
    :data:`MAX_NAME_LENGTH` characters, no ``__``) and the upper-case
    macros (``LAB_15HP_REC_H``, reserved when they start with ``_``).
    """
    problem = c_identifier_problem(name, letter_first=True)
    if problem is not None:
        return problem
    assert isinstance(name, str)
    if len(name) > MAX_DRIVE_NAME_LENGTH:
        return (
            f"expected at most {MAX_DRIVE_NAME_LENGTH} characters (the C prefix "
            f"{name}_{max(ROLES, key=len)} must fit in {MAX_NAME_LENGTH}), got {len(name)}"
        )
    if name.startswith("_"):
        return (
            f"must start with a letter: the generated macros ({name.upper()}_REC_H ...) "
            "would start with '_' and a capital, reserved in C"
        )
    if name.endswith("_"):
        return f"must not end with '_': the C prefix {name}_rec would hold '__', reserved in C"
    for role in ROLES:
        if c_identifier_problem(f"{name}_{role}") is not None:
            return f"makes the C prefix {name}_{role}, which is not a valid C identifier"
    return None


def check_c_identifier(name: object, field: str, max_length: int = MAX_NAME_LENGTH) -> str:
    """Return ``name`` if it can prefix C symbols, else raise InputError naming ``field``.

    ``max_length`` (default 40, the drive-name limit) may be raised for derived
    prefixes such as ``<name>_notch``.
    """
    problem = c_identifier_problem(name, max_length)
    if problem is not None:
        raise InputError(f"{field} = {name!r}: {problem}")
    return name  # type: ignore[return-value]
