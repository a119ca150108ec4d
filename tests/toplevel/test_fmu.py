"""The FMI 2.0 / 3.0 source FMUs of ``recgen build`` and ``recgen fmu`` (docs/fmu.md).

Every FMU of the lab build is validated by fmpy, compiled for the host (fmpy's own
CMake build for one FMI 2 and one FMI 3 FMU; the rest with the build configuration
fmpy reads from each FMU, fmpy's FMI headers and strict warnings), and simulated by
fmpy from an input table: its output must equal the bit-exact reference model
(:func:`recgen.fixedpoint.simulate` on the manifest's Implementation, with the pu
conversion of ``recgen verify``) word for word, under the one-step semantics: u[k]
set at t_k, doStep(t_k, T), y[k] read at t_k + T. A step other than T is refused.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import shutil
import subprocess
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from recgen.cli import main
from recgen.fixedpoint import simulate
from recgen.manifest import load_manifest
from recgen.verify.subject import Io

VARIANTS = ("f64", "f32", "q31", "q15")
N = 400  # samples per run: enabled from zero, held, restarted from init_steady
OFF, ON_AGAIN = 200, 260
_HEADERS = Path(fmpy.__file__).parent / "c-code"
_STRICT = ("-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-Wconversion", "-Wshadow")


@pytest.fixture(scope="module")
def build_dir(lab_build) -> Path:
    return Path(lab_build["first"])


def _fmus(build_dir: Path) -> list[Path]:
    """The filter FMUs of the build (the drive FMU is tested on its own)."""
    return sorted(p for p in (build_dir / "fmu").glob("fmi?/*.fmu") if p.stem != "lab_15hp_drive")


def _compile(unzipdir: Path, cc: str) -> None:
    """The FMU's shared library where fmpy looks for it, from the sources fmpy reads."""
    md = fmpy.read_model_description(str(unzipdir))
    fileset = md.buildConfigurations[0].sourceFileSets[0]
    ident = md.coSimulation.modelIdentifier
    plat = fmpy.platform if md.fmiVersion == "2.0" else fmpy.platform_tuple
    out = unzipdir / "binaries" / plat / f"{ident}.so"
    out.parent.mkdir(parents=True)
    sources = [str(unzipdir / "sources" / f) for f in fileset.sourceFiles]
    cmd = [cc, *_STRICT, "-O1", "-fPIC", "-shared", f"-I{_HEADERS}", f"-I{unzipdir / 'sources'}"]
    subprocess.run([*cmd, *sources, "-o", str(out)], check=True, capture_output=True, text=True)


@pytest.fixture(scope="module")
def compiled(build_dir, tmp_path_factory) -> dict[str, Path]:
    """``fmi<N>/<name>.fmu`` -> its unzipped folder with a host binary."""
    cc = shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        pytest.skip("no C compiler (gcc or clang) to compile the FMUs: install gcc")
    root = tmp_path_factory.mktemp("fmus")
    dirs = {}
    for fmu in _fmus(build_dir):
        key = f"{fmu.parent.name}/{fmu.name}"
        d = root / key.replace("/", "_").removesuffix(".fmu")
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(d)
        dirs[key] = d
    with ThreadPoolExecutor(2) as pool:
        list(pool.map(lambda d: _compile(d, cc), dirs.values()))
    return dirs


def _entry(build_dir: Path, key: str):
    """(manifest record, filter entry) of ``fmi<N>/<drive>_<role>_<variant>.fmu``."""
    variant = key.removesuffix(".fmu").rsplit("_", 1)[1]
    record = load_manifest(build_dir / variant)
    name = key.split("/")[1].removesuffix(f"_{variant}.fmu")
    (entry,) = [f for f in record.filters if f.name == name]
    return record, entry


def _stimulus(entry, variant: str) -> np.ndarray:
    """Random input inside and beyond full scale, with words that sit exactly half an LSB off."""
    rng = np.random.default_rng(23)
    fs = entry.input_full_scale
    u = rng.uniform(-1.1 * fs, 1.1 * fs, N)
    u[20:60] = 0.3 * fs  # a step
    if variant in ("q31", "q15"):
        per_pu = 2.0 ** (31 if variant == "q31" else 15) / fs
        u[60:70] = (np.arange(10) - 4.5 + 1000) / per_pu  # ties: round half to even
    return u


def _expected(entry, variant: str, u, enable, init_steady) -> np.ndarray:
    """The reference model under the FMU's enable / init_steady rules, in pu."""
    io_ = Io(variant, entry.input_full_scale, entry.output_full_scale)
    impl = entry.implementation
    codes = io_.codes(u)
    y = np.zeros(len(u))
    k = 0
    while k < len(u):
        end = k
        while end < len(u) and bool(enable[end]) == bool(enable[k]):
            end += 1
        if enable[k]:
            steady = codes[k] if init_steady[k] else None
            y[k:end] = io_.output_pu(simulate(impl, codes[k:end], steady=steady))
        elif entry.role == "notch":  # bypassed: u in output words
            out = Io(variant, entry.output_full_scale, entry.output_full_scale)
            y[k:end] = out.output_pu(out.codes(u[k:end]))
        k = end
    return y


def _run(unzipdir: Path, u, enable, init_steady, T: float, step: float | None = None):
    t = np.arange(len(u)) * T
    table = np.array(
        list(zip(t, u, enable, init_steady, strict=True)),
        dtype=[("time", float), ("u", float), ("enable", bool), ("init_steady", bool)],
    )
    return fmpy.simulate_fmu(
        str(unzipdir),
        start_time=0.0,
        stop_time=len(u) * T,
        output_interval=T if step is None else step,
        input=table,
        output=["y"],
    )


def test_build_writes_an_fmi2_and_an_fmi3_fmu_per_filter_and_variant(build_dir):
    names = {p.relative_to(build_dir / "fmu").as_posix() for p in build_dir.glob("fmu/*/*")}
    want = {
        f"fmi{v}/lab_15hp_{role}_{var}.fmu"
        for v in ("2", "3")
        for role in ("rec", "notch")
        for var in VARIANTS
    } | {"fmi2/lab_15hp_drive.fmu", "fmi3/lab_15hp_drive.fmu"}
    assert names == want
    with zipfile.ZipFile(build_dir / "fmu/fmi3/lab_15hp_rec_q31.fmu") as zf:
        listed = sorted(zf.namelist())
        assert all(i.date_time == (1980, 1, 1, 0, 0, 0) for i in zf.infolist())
        sources = {n: zf.read(n) for n in listed if n.startswith("sources/lab_15hp_rec.")}
    assert listed == sorted(listed) and listed == [
        "modelDescription.xml",
        "sources/buildDescription.xml",
        "sources/lab_15hp_rec.c",
        "sources/lab_15hp_rec.h",
        "sources/lab_15hp_rec_q31_fmi3.c",
        "sources/recgen_runtime.h",
    ]
    for name, data in sources.items():  # the verified C itself, unchanged
        assert data == (build_dir / "q31" / name.removeprefix("sources/")).read_bytes()


def test_fmpy_finds_no_problem_in_any_fmu(build_dir):
    fmus = sorted((build_dir / "fmu").glob("fmi?/*.fmu"))
    assert len(fmus) == 18
    for fmu in fmus:
        assert validate_fmu(str(fmu)) == [], fmu


def test_fmpy_validation_would_see_a_broken_description(build_dir, tmp_path):
    """The check above can fail: the same FMU with its output's ModelStructure entry gone."""
    src = build_dir / "fmu/fmi2/lab_15hp_rec_q31.fmu"
    with zipfile.ZipFile(src) as zf:
        entries = {n: zf.read(n) for n in zf.namelist()}
    xml = entries["modelDescription.xml"].decode()
    entries["modelDescription.xml"] = xml.replace(
        '<Unknown index="5" dependencies=""/>', ""
    ).encode()
    broken = tmp_path / "broken.fmu"
    with zipfile.ZipFile(broken, "w") as zf:
        for n, data in entries.items():
            zf.writestr(n, data)
    assert validate_fmu(str(broken)) != []


def test_model_description_states_step_units_and_full_scales(build_dir):
    for fmi in ("2", "3"):
        md = fmpy.read_model_description(str(build_dir / f"fmu/fmi{fmi}/lab_15hp_rec_q31.fmu"))
        assert md.defaultExperiment.stepSize == "0.001"
        assert md.coSimulation.canHandleVariableCommunicationStepSize is False
        v = {x.name: x for x in md.modelVariables}
        assert (v["u"].causality, v["u"].min, v["u"].max) == ("input", "-2.0", "2.0")
        assert "1073741824.0 per pu" in v["u"].description  # 2^31 / 2 pu
        assert "2147483648.0 per pu" in v["y"].description  # 2^31 / 1 pu
        assert v["y"].max == repr(1438814044 / 2**31)  # LAB_15HP_REC_OUTPUT_CLAMP in pu
        assert (v["enable"].start, v["init_steady"].start) in (("true", "false"), (True, False))


def test_recgen_fmu_writes_the_same_bytes_as_the_build(build_dir, tmp_path):
    out = tmp_path / "fmus"
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["fmu", str(build_dir), "-o", str(out)]) == 0
        # a second run replaces its own folder; --fmi and --variant pick
        assert main(["fmu", str(build_dir / "q15"), "-o", str(out), "--fmi", "3"]) == 0
    assert sorted(p.name for p in (out / "fmi3").iterdir()) == [
        "lab_15hp_notch_q15.fmu",
        "lab_15hp_rec_q15.fmu",
    ]
    assert not (out / "fmi2").exists()
    with contextlib.redirect_stdout(io.StringIO()) as printed:
        assert main(["fmu", str(build_dir), "-o", str(out), "--variant", "q15", "--json"]) == 0
    record = json.loads(printed.getvalue())
    assert record == {**json.loads((out / "fmu.json").read_text()), "directory": str(out)}
    assert record["command"] == "recgen fmu" and record["variants"] == ["q15"]
    assert sorted(record["files"]) == sorted(
        f"fmi{v}/lab_15hp_{r}_q15.fmu" for v in "23" for r in ("notch", "rec")
    )
    for name, digest in record["files"].items():
        assert hashlib.sha256((out / name).read_bytes()).hexdigest() == digest
    for p in (out / "fmi3").iterdir():
        assert p.read_bytes() == (build_dir / "fmu/fmi3" / p.name).read_bytes()


def test_default_output_is_beside_the_build_folder_never_inside(build_dir, tmp_path):
    from recgen.io.atomic import is_recgen_output

    copy = tmp_path / "lab"
    shutil.copytree(build_dir, copy)
    with contextlib.redirect_stdout(io.StringIO()) as out:
        assert main(["fmu", str(copy / "q31"), "--fmi", "2"]) == 0
    assert f"2 FMUs in {tmp_path / 'lab_fmu'}" in out.getvalue()
    assert sorted(p.name for p in (tmp_path / "lab_fmu" / "fmi2").iterdir()) == [
        "lab_15hp_notch_q31.fmu",
        "lab_15hp_rec_q31.fmu",
    ]
    assert is_recgen_output(copy)  # the build folder is still wholly recgen's


def test_recgen_fmu_refuses_an_edited_source_and_an_absent_variant(build_dir, tmp_path, capsys):
    edited = tmp_path / "q31"
    shutil.copytree(build_dir / "q31", edited)
    src = edited / "lab_15hp_rec.c"
    src.write_text(src.read_text().replace("597998665,", "597998666,", 1))
    assert main(["fmu", str(edited), "-o", str(tmp_path / "a")]) == 2
    assert "lab_15hp_rec.c differs from its manifest: regenerate or restore" in (
        capsys.readouterr().err
    )
    assert main(["fmu", str(edited), "--variant", "q15", "-o", str(tmp_path / "b")]) == 2
    assert "holds no q15 folder" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_fmpy_builds_a_source_fmu_with_its_own_cmake_project(build_dir, tmp_path):
    from fmpy.build import build_platform_binary

    if shutil.which("cmake") is None:
        pytest.skip("cmake not found: fmpy's own build needs it (install cmake)")
    for fmi in ("2", "3"):
        d = tmp_path / fmi
        with zipfile.ZipFile(build_dir / f"fmu/fmi{fmi}/lab_15hp_notch_q15.fmu") as zf:
            zf.extractall(d)
        (tmp_path / f"cmake{fmi}").mkdir()
        with contextlib.redirect_stdout(io.StringIO()):
            build_platform_binary(d, build_dir=tmp_path / f"cmake{fmi}")
        record, entry = _entry(build_dir, f"fmi{fmi}/lab_15hp_notch_q15.fmu")
        u = _stimulus(entry, "q15")[:100]
        on, steady = np.ones(100, bool), np.zeros(100, bool)
        y = _run(d, u, on, steady, entry.sample_time)["y"]
        assert np.array_equal(y[1:], _expected(entry, "q15", u, on, steady))


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_simulated_output_equals_the_reference_word_for_word(build_dir, compiled, fmi):
    enable = np.ones(N, bool)
    enable[OFF:ON_AGAIN] = False
    init_steady = np.zeros(N, bool)
    init_steady[ON_AGAIN:] = True  # the restart is bumpless
    for key, unzipdir in compiled.items():
        if not key.startswith(f"fmi{fmi}/"):
            continue
        record, entry = _entry(build_dir, key)
        u = _stimulus(entry, record.variant)
        res = _run(unzipdir, u, enable, init_steady, entry.sample_time)
        want = _expected(entry, record.variant, u, enable, init_steady)
        # one row per communication point: y(t_0) = 0, then y[k] at t_k + T
        assert len(res) == N + 1 and res["y"][0] == 0.0, key
        assert np.allclose(res["time"], np.arange(N + 1) * entry.sample_time, rtol=0, atol=1e-12)
        got = res["y"][1:]
        assert np.array_equal(got, want), (key, np.flatnonzero(got != want)[:5])
        assert np.any(want[:OFF] != 0.0) and np.any(want[ON_AGAIN:] != 0.0), key
        if entry.role == "rec":
            assert np.all(got[OFF:ON_AGAIN] == 0.0), key
        if record.variant in ("q31", "q15"):  # every output is a whole output word
            words = got * 2.0 ** (31 if record.variant == "q31" else 15) / entry.output_full_scale
            assert np.array_equal(words, np.round(words)), key


def test_init_steady_at_the_start_holds_the_dc_output(build_dir, compiled):
    """A constant input from init_steady: the first output is already the steady one."""
    for key in ("fmi2/lab_15hp_rec_q31.fmu", "fmi3/lab_15hp_rec_f64.fmu"):
        record, entry = _entry(build_dir, key)
        n = 50
        u = np.full(n, 0.25 * entry.input_full_scale)
        on = np.ones(n, bool)
        got = _run(compiled[key], u, on, on, entry.sample_time)["y"][1:]
        assert np.array_equal(got, _expected(entry, record.variant, u, on, on)), key
        dc = float(np.real(entry.gain * np.prod(1 - entry.zeros) / np.prod(1 - entry.poles)))
        assert abs(got[0] - dc * u[0]) < 1e-3 * abs(dc * u[0]), key  # at the design DC gain
        assert np.ptp(got) <= 4 * entry.output_full_scale * 2.0**-31, key  # within 4 LSB


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_a_step_other_than_the_sample_time_is_refused(build_dir, compiled, fmi, capsys):
    key = f"fmi{fmi}/lab_15hp_notch_q31.fmu"
    record, entry = _entry(build_dir, key)
    T = entry.sample_time
    u = np.zeros(10)
    on = np.ones(10, bool)
    for step in (2 * T, 0.5 * T):
        with pytest.raises(fmpy.fmi1.FMICallException, match="DoStep"):
            _run(compiled[key], u, on, ~on, T, step=step)
        out = capsys.readouterr().out
        assert "refused: the communication step size must be the filter's sample time" in out
        assert f"{step!r}" in out


# --------------------------------------------------------------------------- the drive FMU


@pytest.fixture(scope="module")
def load_step_trace():
    """``recgen simulate``'s load step with the f64 REC in the loop (the C kernel)."""
    from recgen.config import load_config
    from recgen.io.resources import example_config
    from recgen.simulate.runner import run_scenario

    drive = load_config(example_config("lab_15hp"))
    return run_scenario(drive, "load_step", compensation="rec", variant="f64").columns


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_drive_fmu_load_step_equals_recgen_simulate(build_dir, tmp_path, load_step_trace, fmi):
    """Speed reference and load torque in per plant step: the trace, number for number."""
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    cc = shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        pytest.skip("no C compiler (gcc or clang) to compile the FMU: install gcc")
    d = tmp_path / "drive"
    with zipfile.ZipFile(build_dir / f"fmu/fmi{fmi}/lab_15hp_drive.fmu") as zf:
        zf.extractall(d)
    _compile(d, cc)
    md = fmpy.read_model_description(str(d))
    h = float(md.defaultExperiment.stepSize)
    assert h == 1.0 / 18000.0  # [simulation] plant_rate's default
    vr = {v.name: v.valueReference for v in md.modelVariables}
    inputs = [vr["speed_reference"], vr["load_torque"]]
    outputs = [vr["motor_speed"], vr["load_speed"], vr["shaft_torque"]]
    c = load_step_trace
    n = len(c["time_s"])
    cls = FMU2Slave if fmi == "2" else FMU3Slave
    ident = md.coSimulation.modelIdentifier
    fmu = cls(guid=md.guid, unzipDirectory=str(d), modelIdentifier=ident, instanceName="drive")
    fmu.instantiate()
    if fmi == "2":
        fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    get = fmu.getReal if fmi == "2" else fmu.getFloat64
    put = fmu.setReal if fmi == "2" else fmu.setFloat64
    got = np.zeros((n, 3))
    got[0] = get(outputs)
    for k in range(n - 1):  # u[k] at t_k, doStep(t_k, h), the plant at t_k + h
        put(inputs, [c["speed_reference_pu"][k], c["load_torque_pu"][k]])
        fmu.doStep(k * h, h)
        got[k + 1] = get(outputs)
    with pytest.raises(fmpy.fmi1.FMICallException):  # the plant step only
        fmu.doStep((n - 1) * h, 2 * h)
    fmu.terminate()
    fmu.freeInstance()
    want = np.column_stack([c["motor_speed_pu"], c["load_speed_pu"], c["shaft_torque_pu"]])
    assert np.array_equal(got, want), np.max(np.abs(got - want), axis=0)
    assert np.ptp(want[:, 2]) > 0.4  # the 0.5 pu load step went through the shaft
