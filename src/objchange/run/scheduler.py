"""Check that an address is a Dask distributed scheduler before any work is sent to it.

Dask's client waits 30 s for an address where nothing listens, and reads whatever a peer that is
no scheduler sends as the length of a message (an SSH or HTTP server's first bytes ask for
exabytes). :func:`check_scheduler` connects to a ``tcp://`` address itself, with a short timeout,
and reads the handshake a scheduler sends first: 8 bytes (little-endian uint64) giving the
length of a message of msgpack frames that holds the ``pickle-protocol`` key. Other schemes
(``tls://``, ``ucx://``, ...) are checked by connecting the client with the same short timeout.
"""

from __future__ import annotations

import socket
import struct
from typing import Any

from objchange.core.errors import InputError

#: Dask's default scheduler port, for an address without one.
DEFAULT_PORT = 8786
#: Seconds allowed to connect and to receive the scheduler's handshake.
CONNECT_TIMEOUT_S = 5.0
#: The longest handshake accepted (a scheduler's is a few hundred bytes).
MAX_HANDSHAKE_BYTES = 1 << 16
_LENGTH = struct.Struct("<Q")


def _error(address: str, what: str) -> InputError:
    return InputError("dask_address", f"expected the address of a Dask scheduler, got "
                      f"{address!r}: {what}")


def _read(sock: socket.socket, n: int) -> bytes:
    data = b""
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        if not chunk:
            break
        data += chunk
    return data


def _tcp_handshake(address: str, host: str, port: int, timeout_s: float) -> None:
    try:
        sock = socket.create_connection((host, port), timeout=timeout_s)
    except TimeoutError:
        raise _error(address, f"no answer within {timeout_s:g} s") from None
    except OSError as exc:
        raise _error(address, f"cannot connect ({exc.strerror or exc})") from None
    with sock:
        try:
            head = _read(sock, _LENGTH.size)
            if len(head) < _LENGTH.size:
                raise _error(address, "the peer closed the connection without a Dask "
                             "handshake")
            (length,) = _LENGTH.unpack(head)
            if not 0 < length <= MAX_HANDSHAKE_BYTES:
                raise _error(address, f"the peer is not a Dask scheduler (it sent {head!r})")
            body = _read(sock, length)
        except TimeoutError:
            raise _error(address, f"the peer sent no Dask handshake within {timeout_s:g} s"
                         ) from None
        except OSError as exc:
            raise _error(address, f"connection lost ({exc.strerror or exc})") from None
    if len(body) < length or b"pickle-protocol" not in body:
        raise _error(address, "the peer is not a Dask scheduler (its first message is no "
                     "Dask handshake)")


def check_scheduler(address: str, *, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """InputError naming ``dask_address`` and ``address`` unless a Dask scheduler answers there
    within ``timeout_s`` seconds (see the module docstring)."""
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, loc = parse_address(address)
        host, port = parse_host_port(loc, DEFAULT_PORT) if scheme == "tcp" else ("", 0)
    except ValueError as exc:
        raise _error(address, f"not an address ({exc})") from None
    if scheme == "tcp":
        _tcp_handshake(address, host, int(port), timeout_s)
    else:
        _check_by_client(address, timeout_s)


def _check_by_client(address: str, timeout_s: float) -> None:
    from distributed import Client

    client: Any = None
    try:
        client = Client(address, timeout=timeout_s)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise _error(address, f"cannot connect ({exc})") from None
    finally:
        if client is not None:
            client.close()
