"""``recgen prbs``: maximum-length sequences, their files, and the C table + injector.

The maximum-length property is checked independently of the generator: a
+/-1 sequence of period N = 2^n - 1 is maximum-length exactly when its
periodic autocorrelation is -1 at every non-zero lag (computed here by FFT).
The C is compiled with gcc and clang under the strict flags and its output
compared sample for sample with the CSV.
"""

from __future__ import annotations

import csv
import io
import subprocess

import numpy as np
import pytest
from cinfra import require

from recgen.cli import main
from recgen.identify.prbs import TAPS, PrbsSpec, lfsr_bits, prbs_files, prbs_sequence
from recgen.verify.build import STRICT_FLAGS


@pytest.mark.parametrize("bits", [b for b in TAPS if b <= 15])
def test_every_register_is_maximum_length(bits):
    seq = 2.0 * lfsr_bits(bits).astype(float) - 1.0
    n = (1 << bits) - 1
    assert seq.size == n
    acf = np.fft.ifft(np.abs(np.fft.fft(seq)) ** 2).real
    assert acf[0] == pytest.approx(n)
    np.testing.assert_allclose(acf[1:], -1.0, atol=1e-6)


def test_sequence_holds_each_bit_divider_samples_and_repeats():
    spec = PrbsSpec(bits=5, divider=3, amplitude=0.04, periods=2)
    seq = prbs_sequence(spec)
    assert seq.size == 2 * 31 * 3 == 2 * spec.period_samples
    assert set(np.unique(seq)) == {-0.04, 0.04}
    np.testing.assert_array_equal(seq[:93], seq[93:])
    np.testing.assert_array_equal(seq[:93:3], seq[1:93:3])


def _run_prbs(tmp_path, *args):
    return main(["prbs", *args, "-o", str(tmp_path)])


def test_cli_writes_the_contract_files_deterministically(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    for out in (a, b):
        argv = ["--bits", "7", "--divider", "2", "--amplitude", "0.05", "--periods", "3"]
        assert _run_prbs(out, *argv) == 0
    names = sorted(p.name for p in a.iterdir())
    assert names == ["manifest.json", "prbs.c", "prbs.csv", "prbs.h", "prbs.npz"]
    for name in names:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    rows = list(csv.DictReader(io.StringIO((a / "prbs.csv").read_text())))
    assert list(rows[0]) == ["sample", "value"]
    assert len(rows) == 127 * 2 * 3
    values = np.array([float(r["value"]) for r in rows])
    np.testing.assert_array_equal(values, prbs_sequence(PrbsSpec(7, 2, 0.05, 3)))
    npz = np.load(a / "prbs.npz")
    np.testing.assert_array_equal(npz["value"], values)
    # a second run over recgen's own folder replaces it
    assert _run_prbs(a, "--bits", "6") == 0
    assert len((a / "prbs.csv").read_text().splitlines()) == 63 * 8 + 1


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--bits", "2"], "--bits 2"),
        (["--bits", "21"], "--bits 21"),
        (["--divider", "0"], "--divider 0"),
        (["--amplitude", "-0.1"], "--amplitude"),
        (["--amplitude", "2"], "counts"),
        (["--amplitude", "0.5 counts"], "whole number"),
        (["--amplitude", "abc"], "--amplitude 'abc'"),
        (["--periods", "0"], "--periods 0"),
    ],
)
def test_bad_options_exit_2_naming_the_option(tmp_path, capsys, argv, words):
    assert _run_prbs(tmp_path / "out", *argv) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


_MAIN = """#include <stdio.h>
#include "prbs.h"
int main(void)
{
    prbs_state_t s;
    unsigned long i;
    prbs_init(&s);
    for (i = 0; i < (unsigned long)PRBS_PERIOD_SAMPLES * PRBS_PERIODS + 5ul; i++) {
        printf("%a\\n", (double)prbs_inject(&s, %s));
    }
    return 0;
}
"""


@pytest.fixture(scope="session")
def prbs_programs(tmp_path_factory):
    """The C of a pu and a counts sequence, built with each available compiler."""
    root = tmp_path_factory.mktemp("prbs_c")
    specs = {"pu": PrbsSpec(9, 3, 0.05, 2), "counts": PrbsSpec(6, 2, 200.0, 3, counts=True)}
    built = {}
    for kind, spec in specs.items():
        folder = root / kind
        folder.mkdir()
        for name, data in prbs_files(spec, "test").items():
            (folder / name).write_bytes(data if isinstance(data, bytes) else data.encode())
        zero = "0" if spec.counts else "0.0f"
        (folder / "main.c").write_text(_MAIN.replace("%s", zero, 1).replace("%%", "%"))
        built[kind] = (spec, folder)
    return built


@pytest.mark.parametrize("cc", ["gcc", "clang"])
@pytest.mark.parametrize("kind", ["pu", "counts"])
def test_c_injector_plays_the_python_sequence_under_strict_flags(prbs_programs, cc, kind):
    require(cc)
    spec, folder = prbs_programs[kind]
    exe = folder / f"prbs_{cc}"
    cmd = [cc, *STRICT_FLAGS, "-O2", "-o", str(exe), "prbs.c", "main.c"]
    subprocess.run(cmd, cwd=folder, check=True, capture_output=True, text=True)
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    got = np.array([float.fromhex(v) for v in out.split()])
    want = prbs_sequence(spec)
    if not spec.counts:
        want = want.astype(np.float32).astype(float)  # the table yields float
    np.testing.assert_array_equal(got[: want.size], want)
    np.testing.assert_array_equal(got[want.size :], 0.0)  # silent after the last period
