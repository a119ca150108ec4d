"""The public API's docstrings follow numpydoc, as python-control writes them.

numpydoc's own validator (``numpydoc.validate``) parses each docstring and
reports what is missing: every parameter named and described in a
Parameters section, a described Returns section, sections in numpydoc's
order. Each entry point of the pipeline is listed here; a new parameter
without its line in the docstring fails the test.
"""

from __future__ import annotations

import pytest

validate = pytest.importorskip("numpydoc.validate", reason="numpydoc not installed").validate

#: The entry points of each stage, in pipeline order.
PUBLIC_API = (
    "recgen.config.load_config",
    "recgen.config.parse_config",
    "recgen.pipeline.parse_variants",
    "recgen.pipeline.design_sha256",
    "recgen.pipeline.discretise",
    "recgen.pipeline.make_build",
    "recgen.pipeline.emit_variant",
    "recgen.pipeline.emit_files",
    "recgen.pipeline.generate_files",
    "recgen.pipeline.default_output_dir",
    "recgen.design.design_drive",
    "recgen.design.rec.design_rec",
    "recgen.design.notch.design_notch",
    "recgen.discrete.discretize",
    "recgen.discrete.ct_dt_difference",
    "recgen.discrete.to_sos",
    "recgen.discrete.norm_of",
    "recgen.fixedpoint.realise.implement",
    "recgen.verify.run.verify_directory",
    "recgen.verify.run.verify_variant",
    "recgen.stages.verify.verify_folder",
    "recgen.stages.verify.verify_emitted",
    "recgen.stages.verify.verify_stage",
    "recgen.stages.simulate.simulate_stage",
    "recgen.stages.sheet.sheet_stage",
    "recgen.stages.sheet.config_identity",
    "recgen.stages.build.run_build",
    "recgen.fmu.filter_fmu",
    "recgen.fmu.folder_fmus",
    "recgen.simulate.runner.run_scenario",
    "recgen.simulate.fmu.drive_fmus",
    "recgen.identify.identify",
    "recgen.api.load",
    "recgen.api.build",
    "recgen.api.Result.filter_ss",
    "recgen.api.Result.sos",
    "recgen.api.Result.systems",
    "recgen.api.Result.plant",
    "recgen.api.Result.loops",
    "recgen.export.matlab",
    "recgen.config.loader.parse_sections",
)

#: numpydoc codes that must not occur: no docstring (GL08), sections out of order (GL07),
#: a parameter not documented (PR01) or documented but absent (PR02), a parameter or a
#: returned value without a description (PR07, RT03), no Returns section (RT01).
REQUIRED = {"GL08", "GL07", "PR01", "PR02", "PR07", "RT01", "RT03"}


@pytest.mark.parametrize("name", PUBLIC_API)
def test_public_function_has_numpydoc_sections(name):
    result = validate(name)
    problems = [f"{code}: {message}" for code, message in result["errors"] if code in REQUIRED]
    assert problems == [], f"{name}: " + "; ".join(problems)


def test_validator_catches_a_missing_parameter():
    """The check can fail: a docstring without a Parameters section is reported."""
    import recgen.pipeline

    def undocumented(drive):
        """Do something with ``drive``."""
        return drive

    recgen.pipeline._undocumented_for_test = undocumented  # type: ignore[attr-defined]
    try:
        codes = {code for code, _ in validate("recgen.pipeline._undocumented_for_test")["errors"]}
    finally:
        del recgen.pipeline._undocumented_for_test  # type: ignore[attr-defined]
    assert {"PR01", "RT01"} <= codes
