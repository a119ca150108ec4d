"""The names every stage shares: filter roles, number-format variants, C identifier rules.

This is the ground floor of the package (it imports only
:mod:`recgen.errors`): the config checks a drive name against the same rules
the code generator applies to a C prefix, and every stage iterates the same
roles and variants, so each is defined once, here.
"""

from __future__ import annotations

import re

from recgen.errors import InputError

__all__ = [
    "ROLES",
    "VARIANTS",
    "CMSIS_VARIANTS",
    "MAX_NAME_LENGTH",
    "RUNTIME_ABI",
    "c_identifier_problem",
    "check_c_identifier",
]

#: Filters emitted per drive, in file order: C prefix ``<drive>_<role>``.
ROLES = ("rec", "notch")
#: Number formats a filter is emitted in, in canonical order.
VARIANTS = ("f64", "f32", "q31", "q15")
#: Coefficients for CMSIS-DSP's own biquad kernels (recgen.cmsis): opt-in, not part of "all".
CMSIS_VARIANTS = ("cmsis_q31", "cmsis_q15", "cmsis_f32")
#: Must equal RECGEN_RUNTIME_ABI in c_runtime/recgen_runtime.h (checked by the C with #error);
#: part of every coefficient table's CRC header word.
RUNTIME_ABI = 5
#: Longest drive name (it prefixes every generated symbol).
MAX_NAME_LENGTH = 40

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


def check_c_identifier(name: object, field: str, max_length: int = MAX_NAME_LENGTH) -> str:
    """Return ``name`` if it can prefix C symbols, else raise InputError naming ``field``.

    ``max_length`` (default 40, the drive-name limit) may be raised for derived
    prefixes such as ``<name>_notch``.
    """
    problem = c_identifier_problem(name, max_length)
    if problem is not None:
        raise InputError(f"{field} = {name!r}: {problem}")
    return name  # type: ignore[return-value]
