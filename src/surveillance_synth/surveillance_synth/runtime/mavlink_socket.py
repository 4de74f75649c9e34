"""The socket under a MAVLink link: pymavlink's connection strings, datagrams by sender.

``udpin:HOST:PORT`` listens (PX4 SITL sends its offboard link to 14540, ArduPilot SITL
``--out=udp:127.0.0.1:14550`` to 14550), ``udpout:HOST:PORT`` sends to a listener (and
hears its answers), ``tcp:HOST:PORT`` connects. pymavlink opens the socket; the bytes
are parsed here, one MAVLink 2 parser per sender (so that a stranger's bytes never mix
with the autopilot's), and each message comes with the address it came from. A listener
answers one address only, the one :attr:`MavlinkSocket.peer` names (the autopilot's,
pinned by the link), where pymavlink's ``udpin`` would answer everyone who ever spoke.
"""

from __future__ import annotations

import contextlib
import ipaddress
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from surveillance_synth.formats.errors import InputError

#: The connection kinds taken, and whether each listens.
KINDS = {"udpin": True, "udpout": False, "tcp": False}
#: Senders a listener keeps a parser for (more share one).
MAX_SENDERS = 64
#: The largest UDP datagram read.
DATAGRAM = 65535


class MavlinkConnectionError(InputError):
    """A connection string the bridge cannot take; the text says what was expected."""


def check_connection(text: str) -> tuple[str, str, int]:
    """``KIND:HOST:PORT`` split and checked (:class:`MavlinkConnectionError` otherwise)."""
    parts = text.split(":")
    if len(parts) != 3 or parts[0] not in KINDS:
        raise MavlinkConnectionError(
            f"connection: expected udpin:HOST:PORT, udpout:HOST:PORT or tcp:HOST:PORT, got {text!r}"
        )
    kind, host, port_text = parts
    try:
        port = int(port_text)
        ipaddress.ip_address(host)
    except ValueError:
        raise MavlinkConnectionError(
            f"connection: expected a numeric IPv4 address and a port, got {text!r}"
        ) from None
    if not 0 < port < 65536:
        raise MavlinkConnectionError(f"connection: port {port} is not in 1..65535")
    return kind, host, port


class _Sink:
    """Where a parser's :meth:`send` writes: the socket, to the peer."""

    def __init__(self, owner: MavlinkSocket) -> None:
        self.owner = owner

    def write(self, buf: bytes) -> None:
        self.owner.write(bytes(buf))


def parser(file: Any, system: int, component: int) -> Any:
    """A MAVLink 2 parser and encoder (pymavlink's, robust: bad bytes become BAD_DATA)."""
    mav = mavlink.MAVLink(file, srcSystem=system, srcComponent=component)
    mav.robust_parsing = True
    return mav


class MavlinkSocket:
    """A connection of ``text`` (:func:`check_connection`) as ``system``/``component``."""

    def __init__(self, text: str, system: int, component: int) -> None:
        self.kind, self.host, self.port = check_connection(text)
        self.listens = KINDS[self.kind]
        try:
            self.conn = mavutil.mavlink_connection(
                text, source_system=system, source_component=component
            )
        except OSError as exc:
            raise MavlinkConnectionError(f"connection {text}: {exc.strerror or exc}") from None
        self.mav = parser(_Sink(self), system, component)
        self.system, self.component = system, component
        self.parsers: dict[object, Any] = {}
        #: the address written to (a listener's: set by the caller, None: nobody yet)
        self.peer: object = None if self.listens else (self.host, self.port)
        self.errors = 0

    def _parser(self, address: object) -> Any:
        mav = self.parsers.get(address)
        if mav is None:
            if len(self.parsers) >= MAX_SENDERS:
                address = "others"
                mav = self.parsers.get(address)
            if mav is None:
                mav = self.parsers[address] = parser(None, self.system, self.component)
        return mav

    def _datagram(self) -> tuple[bytes, object] | None:
        if self.kind == "tcp":
            data = self.conn.recv()
            return (bytes(data), (self.host, self.port)) if data else None
        try:
            data, address = self.conn.port.recvfrom(DATAGRAM)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError:  # ECONNREFUSED of a udpout whose listener is not up yet
            self.errors += 1
            return None
        return data, address

    def read(self, limit: int) -> tuple[list[tuple[Any, object]], bool]:
        """Messages waiting, each with its sender, at most ``limit``; whether more wait."""
        out: list[tuple[Any, object]] = []
        while len(out) < limit:
            got = self._datagram()
            if got is None:
                return out, False
            data, address = got
            messages = self._parser(address).parse_buffer(data) or []
            out += [(m, address) for m in messages]
        return out, True

    def write(self, buf: bytes) -> None:
        """Bytes to the peer (nothing while a listener has none)."""
        if self.peer is None:
            return
        try:
            if self.kind == "tcp":
                self.conn.write(buf)
            else:
                self.conn.port.sendto(buf, self.peer)
        except OSError:
            self.errors += 1

    def send(self, msg: Any) -> None:
        """A message to the peer, encoded as this system and component."""
        self.mav.send(msg)

    def close(self) -> None:
        """Close the socket."""
        with contextlib.suppress(OSError):
            self.conn.close()
