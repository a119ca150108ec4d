"""One Build per run: nothing designed, quantised or word-optimised twice, one identity.

Counted during conftest's first lab build (``lab_build["calls"]``, see
tests/support/_callcount.py), so this adds no build of its own. The expected counts
come from the pipeline's shape, not from the run: the lab drive designed
once (``design_drive``, ``design_rec``, ``design_notch`` on its identity),
each designed filter discretised once (the vendor round trip discretises
only the filter rebuilt from the printed parameters), each of the 2 filters x 4 variants
implemented once (the vetting samples all four whatever ``--variant``
says), and the word optimiser run only inside those fixed-point
implementations.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

from recgen.core.drive import drive_sha256
from recgen.io.resources import example_config

ROLES = ("rec", "notch")
VARIANTS = ("f64", "f32", "q31", "q15")


def _lab_sha() -> str:
    from recgen.config import load_config

    return drive_sha256(load_config(example_config("lab_15hp")))


def test_build_designs_implements_and_optimises_once(lab_build):
    calls = lab_build["calls"]
    sha = _lab_sha()
    for stage in ("design_drive", "design_rec", "design_notch"):
        assert calls[stage].get(sha) == 1, (stage, calls[stage])
    out = Path(lab_build["first"])
    for entry in json.loads((out / "q31" / "manifest.json").read_text())["filters"]:
        zpk = json.dumps(entry["continuous"], sort_keys=True)  # the designed filter, as stored
        assert calls["discretize"][hashlib.sha256(zpk.encode()).hexdigest()] == 1, entry["role"]
    assert calls["implement"] == {f"{r}/{v}": 1 for r in ROLES for v in VARIANTS}
    words = calls["optimise_words"]
    assert "outside" not in words  # no word optimisation but the implementations' own
    assert set(words) == {f"{r}/{v}" for r in ROLES for v in ("q31", "q15")}
    floats = calls["optimise_float32_words"]  # f32 words are chosen too, f64 words are not
    assert floats == {f"{r}/f32": 1 for r in ROLES}


def test_one_drive_identity_everywhere(lab_build):
    """design.json, build.json, every manifest and every C banner name the same drive sha256."""
    out = Path(lab_build["first"])
    sha = _lab_sha()
    assert json.loads((out / "design.json").read_text())["input_sha256"] == sha
    assert json.loads((out / "build.json").read_text())["design_sha256"] == sha
    for v in VARIANTS:
        assert json.loads((out / v / "manifest.json").read_text())["design_sha256"] == sha
        for path in sorted((out / v).glob("lab_15hp_*.[ch]")):
            banner = re.search(r"Design input sha256: ([0-9a-f]{64})", path.read_text())
            assert banner is not None and banner.group(1) == sha, path.name
