"""Real faults for tests: read-only files and folders, a full file system.

``read_only`` makes a path truly unwritable, also for root (who ignores permission bits): the
immutable attribute (``chattr +i``) as root, ``chmod a-w`` otherwise. ``run_on_full_disk`` runs
Python code with a tiny tmpfs mounted over a folder, in a user + mount namespace (``unshare -rm``),
so writes into it fail with ENOSPC as on a full disk. ``run_on_read_only_mount`` runs it with a
folder bind-mounted read-only over itself the same way (EROFS, as on a read-only medium).
"""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest


@contextmanager
def read_only(*paths: Path) -> Iterator[None]:
    """``paths`` (files or folders) cannot be written inside the block."""
    if os.geteuid() == 0:
        if shutil.which("chattr") is None:
            pytest.skip("root needs chattr to make a file read-only")
        done = subprocess.run(["chattr", "+i", *map(str, paths)], capture_output=True)
        if done.returncode != 0:
            pytest.skip(f"chattr +i failed: {done.stderr.decode().strip()}")
        try:
            yield
        finally:
            subprocess.run(["chattr", "-i", *map(str, paths)], check=True)
        return
    modes = {p: p.stat().st_mode for p in paths}
    for p in paths:
        p.chmod(modes[p] & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    try:
        yield
    finally:
        for p, mode in modes.items():
            p.chmod(mode)


def run_on_full_disk(folder: Path, code: str, *, size_kib: int,
                     timeout_s: float = 120) -> subprocess.CompletedProcess[str]:
    """Run Python ``code`` with a ``size_kib`` KiB tmpfs mounted over ``folder`` (created
    here); what the code writes there is gone afterwards, so it checks (and prints) itself."""
    folder.mkdir(parents=True, exist_ok=True)
    script = f'mount -t tmpfs -o size={size_kib}k objchange-full "$1" && shift && exec "$@"'
    return _in_mount_namespace(folder, script, code, timeout_s)


def run_on_read_only_mount(folder: Path, code: str, *,
                           timeout_s: float = 120) -> subprocess.CompletedProcess[str]:
    """Run Python ``code`` with the existing ``folder`` mounted read-only (its files as they
    are; nothing can be created, changed or removed there, also by root)."""
    script = 'mount --bind "$1" "$1" && mount -o remount,ro,bind "$1" && shift && exec "$@"'
    return _in_mount_namespace(folder, script, code, timeout_s)


def _in_mount_namespace(folder: Path, script: str, code: str,
                        timeout_s: float) -> subprocess.CompletedProcess[str]:
    """Run ``sh -c script sh folder python -c code`` in a private user + mount namespace."""
    if shutil.which("unshare") is None:
        pytest.skip("needs unshare for a private mount")
    probe = subprocess.run(["unshare", "-rm", "true"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip("user namespaces are not available here")
    import objchange

    env = {**os.environ, "PYTHONPATH": str(Path(objchange.__file__).resolve().parents[1])}
    return subprocess.run(
        ["unshare", "-rm", "sh", "-c", script, "sh", str(folder), sys.executable, "-c", code],
        capture_output=True, text=True, timeout=timeout_s, env=env)


def private_folder(path: Path) -> Path:
    """Make folder ``path`` with mode 0700 and, where this process may, another group than its
    own (any group for root, else another of the user's groups)."""
    path.mkdir()
    path.chmod(0o700)
    groups = [g for g in os.getgroups() if g != path.stat().st_gid] or (
        [1] if os.geteuid() == 0 else [])
    if groups:
        os.chown(path, -1, groups[0])
    return path


def one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    """The one line the command wrote to stderr (an assertion error for more or fewer)."""
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]
