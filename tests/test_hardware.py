"""objchange.components.hardware: which CPUs run bf16, and what a bf16 request says where the
CPU cannot (the real CPU of the machine, and hand-made flag sets of real CPUs)."""

from __future__ import annotations

from pathlib import Path

import pytest

from cpu import lacks_cpu_bf16, needs_cpu_bf16
from objchange.cli import main
from objchange.components.hardware import (
    check_bf16_runs,
    missing_bf16_features,
    resolve_precision,
)

#: /proc/cpuinfo flags (the relevant part) of the two kinds of machine this project runs on.
EPYC_AVX2 = frozenset(["sse4_2", "avx", "avx2", "fma", "f16c", "bmi2", "sha_ni"])
XEON_AMX = frozenset(["avx2", "fma", "avx512f", "avx512dq", "avx512bw", "avx512vl",
                      "avx512_bf16", "amx_tile"])


@pytest.mark.parametrize(("flags", "missing"), [
    (EPYC_AVX2, "AVX512BW, AVX512DQ, AVX512VL (or AVX-NE-CONVERT)"),
    (EPYC_AVX2 | {"avx512bw", "avx512vl"}, "AVX512DQ (or AVX-NE-CONVERT)"),
    (XEON_AMX, None),
    (XEON_AMX - {"avx512_bf16", "amx_tile"}, None),  # emulated bf16 on plain AVX-512
    (EPYC_AVX2 | {"avx_ne_convert"}, None),
    (None, None),  # unknown flags: PyTorch decides
])
def test_missing_features(flags: frozenset[str] | None, missing: str | None) -> None:
    assert missing_bf16_features(flags) == missing


def test_auto_and_fp32_never_fail() -> None:
    assert resolve_precision("fp32", "cpu") == "fp32"
    assert resolve_precision("auto", "cpu") in ("fp32", "bf16")


@lacks_cpu_bf16
def test_bf16_request_names_the_missing_features(capsys: pytest.CaptureFixture[str],
                                                 shared_dir: Path, tmp_path: Path) -> None:
    lacks = r"^precision: 'bf16' needs CPU features this CPU lacks: AVX512BW"
    with pytest.raises(ValueError, match=lacks):
        resolve_precision("bf16", "cpu")
    with pytest.raises(ValueError, match=lacks):
        check_bf16_runs("cpu")
    check_bf16_runs("cuda")  # not the CPU's business
    assert resolve_precision("auto", "cpu") == "fp32"
    frames = shared_dir / "data/cdnet2014/baseline/pedestrians/input"
    for flag in ("--precision", "--yolo-precision"):
        code = main(["detect", str(frames / "in000300.jpg"), str(frames / "in000400.jpg"),
                     "--out", str(tmp_path / "out"), flag, "bf16", "--device", "cpu"])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2
        assert err == [f"objchange detect: error: {flag}: 'bf16' needs CPU features this CPU "
                       "lacks: AVX512BW, AVX512DQ, AVX512VL (or AVX-NE-CONVERT); use 'fp32' or "
                       "'auto'"], err
        assert not (tmp_path / "out").exists()


@needs_cpu_bf16
def test_bf16_request_is_taken() -> None:
    assert resolve_precision("bf16", "cpu") == "bf16"
    check_bf16_runs("cpu")
