"""Cortex-M cross builds: golden vectors under qemu, sizes and stack use.

Cortex-M4F (hard float, ``mps2-an386``) runs the f32, q31 and q15 golden
programs, Cortex-M3 (``mps2-an385``) the q31 and q15 ones, both under CTest
through qemu-system-arm with semihosting (the program's exit status is
qemu's). Cortex-M0+ is built and sized only. Fixed point must match the
host's Python reference bit for bit; f32 within its stated tolerance.
"""

from __future__ import annotations

import json
import subprocess

import pytest
from cinfra import REPO, cmake_build, ctest, require, shared_filter_dirs

TOOLCHAIN = REPO / "cmake" / "arm-none-eabi.cmake"

#: core -> variants whose golden vectors must pass there under qemu
RUNS = {"cortex-m4f": ("f32", "q31", "q15"), "cortex-m3": ("q31", "q15")}


@pytest.fixture(scope="session")
def generated(tmp_path_factory):
    root, origin = shared_filter_dirs(tmp_path_factory)
    print(f"filter directories: {origin} ({root})")
    return root


@pytest.fixture(scope="session")
def builder(generated, tmp_path_factory):
    """Build a core's directory once per session, on first use."""
    builds = {}

    def build_for(cpu: str):
        require("cmake", "arm-none-eabi-gcc", "arm-none-eabi-size")
        if cpu not in builds:
            build = tmp_path_factory.mktemp(f"build-{cpu}")
            cmake_build(
                build,
                "--toolchain",
                str(TOOLCHAIN),
                f"-DRECGEN_CPU={cpu}",
                f"-DRECGEN_FILTER_DIR={generated}",
            )
            builds[cpu] = build
        return cpu, builds[cpu]

    return build_for


@pytest.fixture(params=["cortex-m4f", "cortex-m3", "cortex-m0plus"])
def cross_build(request, builder):
    return builder(request.param)


@pytest.mark.parametrize("cpu", sorted(RUNS))
def test_golden_vectors_under_qemu(builder, cpu):
    require("qemu-system-arm")
    cpu, build = builder(cpu)
    wanted = RUNS[cpu]
    regex = "^golden_(" + "|".join(wanted) + ")$"
    done = ctest(build, "-R", regex, "-V")
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr
    for variant in wanted:
        assert f"golden vectors {variant}: all cases pass" in done.stdout
    # the emulator really ran them
    assert "qemu-system-arm" in done.stdout
    machine = {"cortex-m4f": "mps2-an386", "cortex-m3": "mps2-an385"}[cpu]
    assert machine in done.stdout
    if cpu == "cortex-m3":
        fixed = [ln for ln in done.stdout.splitlines() if ": ok " in ln]
        assert fixed and all(ln.endswith("max |error| 0 LSB") for ln in fixed)


def test_elf_is_for_the_core(cross_build):
    """The programs are Thumb ELF for the requested core (hard-float ABI on the M4F)."""
    cpu, build = cross_build
    elf = build / "test_vectors_q15"
    done = subprocess.run(
        ["arm-none-eabi-readelf", "-A", "-h", str(elf)], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    out = done.stdout
    assert "Machine:                           ARM" in out
    arch = {"cortex-m4f": "v7E-M", "cortex-m3": "v7", "cortex-m0plus": "v6S-M"}[cpu]
    assert f"Tag_CPU_arch: {arch}" in out, out
    assert ("Tag_ABI_VFP_args: VFP registers" in out) == (cpu == "cortex-m4f")
    # code at 0x00000000: the entry point (reset handler) sits in the first flash page
    entry = int(out.split("Entry point address:")[1].split()[0], 16)
    assert 0 < entry < 0x10000


def test_size_and_stack_report(cross_build, generated):
    """Every filter object is sized and its step function's stack use is known and small."""
    cpu, build = cross_build
    for variant in ("f32", "q31", "q15"):
        report = json.loads((build / f"recgen_sizes_{variant}.json").read_text())
        assert report["cpu"] == cpu and report["variant"] == variant
        manifest = json.loads((generated / variant / "manifest.json").read_text())
        assert len(report["objects"]) == len(manifest["filters"])
        for obj in report["objects"]:
            assert obj["text"] > 0
            step = obj["stack"][f"{obj['filter']}_step"]
            assert step["kind"] == "static"  # no alloca/VLA: a fixed, provable stack
            assert 0 <= step["bytes"] <= 256
            # cross-check the text size against the toolchain's own tool
            objects = list(build.glob(f"CMakeFiles/recgen_filters_{variant}.dir/**/*.obj"))
            match = [o for o in objects if o.name == f"{obj['filter']}.c.obj"]
            assert len(match) == 1
            size = subprocess.run(
                ["arm-none-eabi-size", "-B", str(match[0])], capture_output=True, text=True
            )
            assert int(size.stdout.splitlines()[1].split()[0]) == obj["text"]


def test_qemu_exit_status_is_the_programs(tmp_path):
    """A program that returns 7 makes qemu exit 7: the basis of every CTest verdict above."""
    require("arm-none-eabi-gcc", "qemu-system-arm")
    src = tmp_path / "seven.c"
    src.write_text('#include <stdio.h>\nint main(void) { printf("hello\\n"); return 7; }\n')
    elf = tmp_path / "seven.elf"
    targets = REPO / "targets"
    cc = subprocess.run(
        [
            "arm-none-eabi-gcc",
            "-mcpu=cortex-m3",
            "-mthumb",
            "-O2",
            "--specs=rdimon.specs",
            "-nostartfiles",
            f"-L{targets}",
            f"-T{targets / 'mps2-an385.ld'}",
            str(src),
            str(targets / "startup.c"),
            "-o",
            str(elf),
        ],
        capture_output=True,
        text=True,
    )
    assert cc.returncode == 0, cc.stderr
    run = subprocess.run(
        [
            "qemu-system-arm",
            "-M",
            "mps2-an385",
            "-cpu",
            "cortex-m3",
            "-nographic",
            "-monitor",
            "none",
            "-semihosting-config",
            "enable=on,target=native",
            "-kernel",
            str(elf),
        ],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert run.stdout.strip() == "hello"
    assert run.returncode == 7


#: the cores and variants of benchmarks/results.md's size-and-stack table
SIZE_TABLE = {
    "cortex-m4f": ("f32", "q31", "q15"),
    "cortex-m3": ("q31", "q15"),
    "cortex-m0plus": ("q31", "q15"),
}


def test_committed_size_table_is_current(cross_build):
    """Every size-and-stack line of benchmarks/results.md equals this build's (deterministic)."""
    from recgen.cortexm.table import size_line

    cpu, build = cross_build
    committed = set((REPO / "benchmarks" / "results.md").read_text().splitlines())
    for variant in SIZE_TABLE[cpu]:
        report = json.loads((build / f"recgen_sizes_{variant}.json").read_text())
        for obj in report["objects"]:
            line = size_line(cpu, variant, obj)
            assert line in committed, (
                "benchmarks/results.md is stale: run `python benchmarks/bench_cmsis.py`; "
                f"missing line:\n{line}"
            )
