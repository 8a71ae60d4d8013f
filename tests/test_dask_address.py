"""``--dask`` with an address where no Dask scheduler answers (issue 19, T9 / T10): one line
naming the flag and the address, exit code 2, at once (not after Dask's 30 s wait, nor a
multi-exabyte allocation from a peer's first bytes read as a message length); a real scheduler
passes the check."""

from __future__ import annotations

import json
import socket
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from objchange.cli import main

distributed = pytest.importorskip("distributed")

from objchange.run.scheduler import check_scheduler  # noqa: E402

FRAMES = "data/cdnet2014/baseline/pedestrians/input"


@pytest.fixture
def manifest(tmp_path: Path, shared_dir: Path) -> Path:
    a, b = (str(shared_dir / FRAMES / f"in{n:06d}.jpg") for n in (301, 302))
    path = tmp_path / "m.json"
    path.write_text(json.dumps({"pairs": [{"id": "p", "reference": a, "query": b,
                                           "changes": [[10, 10, 60, 80]]}]}))
    return path


def free_port() -> int:
    """A local port nothing listens on (bound, then closed)."""
    with socket.create_server(("127.0.0.1", 0)) as s:
        return int(s.getsockname()[1])


@pytest.fixture
def talker() -> Iterator[tuple[str, list[bytes]]]:
    """A TCP server that sends what the test puts in its list on each connection (nothing for
    an empty list) and keeps the connection open until the peer closes it: an SSH-like server
    speaks first, an HTTP-like one waits for a request."""
    said: list[bytes] = []
    server = socket.create_server(("127.0.0.1", 0))

    def serve() -> None:
        while True:
            try:
                conn, _ = server.accept()
            except OSError:  # closed
                return
            with conn:
                try:
                    if said:
                        conn.sendall(said[0])
                    conn.recv(1024)
                except OSError:  # the peer reset the connection
                    pass

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    yield f"tcp://127.0.0.1:{server.getsockname()[1]}", said
    server.close()


def run_with(address: str, manifest: Path, tmp_path: Path,
             capsys: pytest.CaptureFixture[str]) -> str:
    assert main(["evaluate", str(manifest), "--methods", "sift", "--dask", address, "--quiet",
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"objchange evaluate: error: --dask: expected the address of a "
                             f"Dask scheduler, got {address!r}: ")
    assert not (tmp_path / "o" / "predictions").exists()
    return err[0]


def test_nothing_listening_is_one_line_at_once(manifest: Path, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    line = run_with(f"tcp://127.0.0.1:{free_port()}", manifest, tmp_path, capsys)
    assert line.endswith("cannot connect (Connection refused)")


def test_a_peer_that_is_no_scheduler_is_one_line(
        manifest: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        talker: tuple[str, list[bytes]]) -> None:
    address, said = talker
    said.append(b"SSH-2.0-OpenSSH_9.6\r\n")
    line = run_with(address, manifest, tmp_path, capsys)
    assert line.endswith("the peer is not a Dask scheduler (it sent b'SSH-2.0-')")


def test_a_silent_peer_and_a_bad_address_are_errors(talker: tuple[str, list[bytes]]) -> None:
    address, _ = talker
    with pytest.raises(ValueError, match=r"the peer sent no Dask handshake within 0.3 s$"):
        check_scheduler(address, timeout_s=0.3)
    with pytest.raises(ValueError, match=r"got 'tcp://\[::1': not an address"):
        check_scheduler("tcp://[::1")


def test_a_real_scheduler_passes() -> None:
    with distributed.LocalCluster(n_workers=0, processes=False, protocol="tcp://",
                                  dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://")
        check_scheduler(cluster.scheduler_address)
        check_scheduler(cluster.scheduler_address.removeprefix("tcp://"))
