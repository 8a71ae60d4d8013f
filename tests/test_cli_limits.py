"""Sizes and counts bounded before any work (issue 19): the working long side, the number of
local worker processes; one line naming the flag, exit code 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from faults import one_error_line
from objchange.cli import main
from objchange.core.resize import MAX_LONG_SIDE, working_size
from synthetic import frame_files


@pytest.fixture
def frames(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    return frame_files(tmp_path_factory.mktemp("frames"), 2)


def test_working_long_side_has_a_maximum() -> None:
    assert working_size(360, 240, long_side=MAX_LONG_SIDE) == (4096, 2720)
    with pytest.raises(ValueError, match=r"^long_side: expected at most 4096, got 4128$"):
        working_size(360, 240, long_side=MAX_LONG_SIDE + 32)


@pytest.mark.parametrize("command", ["detect", "index"])
def test_long_side_over_the_maximum_is_one_line_before_any_work(
        tmp_path: Path, frames: list[Path], capsys: pytest.CaptureFixture[str],
        command: str) -> None:
    a, b = map(str, frames)
    argv = {"detect": ["detect", a, b, "--method", "sift", "--out", str(tmp_path / "o")],
            "index": ["index", a, b, "--methods", "sift", "--db", str(tmp_path / "s.sqlite")],
            }[command]
    for value in ("100000", "4128", "0", "1000"):
        assert main([*argv, "--long-side", value]) == 2
        assert one_error_line(capsys) == (
            f"objchange {command}: error: --long-side: expected a multiple of 32 from 32 to "
            f"4096, got {value}")
    assert list(tmp_path.iterdir()) == []


def test_workers_over_the_maximum_is_one_line_before_any_work(
        tmp_path: Path, frames: list[Path], capsys: pytest.CaptureFixture[str]) -> None:
    manifest = tmp_path / "m.json"
    manifest.write_text(json.dumps({"pairs": [{"id": "p", "reference": str(frames[0]),
                                               "query": str(frames[1]), "changes": []}]}))
    for value in ("2147483648", "257", "-1"):
        assert main(["evaluate", str(manifest), "--methods", "sift", "--workers", value,
                     "--out", str(tmp_path / "o")]) == 2
        assert one_error_line(capsys) == (
            f"objchange evaluate: error: --workers: expected 0 to 256, got {value}")
    assert list(tmp_path.iterdir()) == [manifest]
    from objchange.run.executors import local_pool

    with pytest.raises(ValueError, match=r"^workers: expected 1 to 256, got 257$"):
        local_pool(257)
