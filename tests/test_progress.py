from __future__ import annotations

import io

from objchange.io.progress import Progress


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_log_output_has_one_line_per_tenth() -> None:
    out = io.StringIO()
    assert list(Progress(range(100), total=100, label="pairs", stream=out)) == list(range(100))
    lines = out.getvalue().splitlines()
    assert len(lines) == 11 and lines[0].startswith("pairs 0/100")
    assert lines[-1].startswith("pairs 100/100")


def test_terminal_output_redraws_in_place_and_ends_with_newline() -> None:
    out = Tty()
    list(Progress(range(3), total=3, label="index", stream=out))
    text = out.getvalue()
    assert text.count("\r") == 5 and text.endswith("\n") and "index 3/3" in text


def test_disabled_is_silent() -> None:
    out = io.StringIO()
    list(Progress(range(3), total=3, label="x", stream=out, enabled=False))
    assert out.getvalue() == ""
