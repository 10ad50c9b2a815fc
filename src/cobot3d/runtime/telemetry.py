"""Telemetry: a decimated state stream on UDP, and a command channel back.

The runner *binds* the telemetry address (``--telemetry udp://127.0.0.1:PORT`` means it
listens there). Tools subscribe by sending a ``subscribe`` datagram to that port; from
then on every published state reaches them. The same socket takes commands.

Datagrams are small UTF-8 JSON objects (one per datagram):

* subscriber → publisher: ``"subscribe"`` (bare word) or ``{"cmd": "subscribe"}``,
  ``{"cmd": "unsubscribe"}``, ``{"cmd": "mode", "mode": "PATH"}`` (a
  :class:`~cobot3d.types.Mode` name, any case, or its number), ``{"cmd": "rearm"}``,
  ``{"cmd": "stop"}``, ``{"cmd": "estop"}``, ``{"cmd": "push", "target_mm": [x, y, z]}``
  (drag the handle toward that point of {B}; ``null`` lets go — only where the owner
  accepts pushes, see :class:`TelemetryPublisher`);
* publisher → subscriber: ``{"type": "state", "seq": n, …the owner's fields…}``, and in
  reply to a datagram: ``{"type": "subscribed", "rate_hz": r}``,
  ``{"type": "unsubscribed"}``, ``{"type": "ack", "cmd": c}`` or
  ``{"type": "error", "error": message}``.

In a state, enums are sent by name, tuples as lists and non-finite numbers as ``null``.

:class:`TelemetryPublisher` needs no thread: its owner calls :meth:`~TelemetryPublisher.
publish` (decimated to ``rate_hz``) and :meth:`~TelemetryPublisher.poll_commands`
(non-blocking) from its own loop — the log-writer side process, not the 1 kHz loop.
:class:`TelemetryClient` is the other end, for tools and tests. Constructors open no
socket; ``open()`` (or ``with``) does, ``close()`` closes.
"""

from __future__ import annotations

import json
import math
import select
import socket
import time
from enum import Enum
from types import TracebackType
from typing import Any, NamedTuple

from cobot3d.errors import ConfigError
from cobot3d.types import Mode

__all__ = [
    "COMMANDS",
    "TelemetryClient",
    "TelemetryCommand",
    "TelemetryPublisher",
    "parse_udp_address",
]

Address = tuple[str, int]

#: The commands a subscriber may send (besides subscribe / unsubscribe).
#: ``estop``: the safe state LOCK now (the run goes on, locked, until ``rearm`` or ``stop``)
#: ``push``: the person's hand pulls the handle toward ``target_mm`` (a simulated robot's
#: person, :class:`cobot3d.view.human.DragHuman`); ``target_mm`` null: let go
COMMANDS: tuple[str, ...] = ("mode", "rearm", "stop", "estop", "push")

#: A push target's bound (mm, each coordinate): far beyond any cobot's reach, so only a
#: malformed message is refused
PUSH_LIMIT_MM = 10_000.0

_MAX_DATAGRAM = 2048  # incoming (commands); states are sent whatever their size
_MAX_DRAIN = 64  # datagrams read per poll
_MAX_PENDING = 64  # commands kept until poll_commands


def parse_udp_address(url: str) -> Address:
    """``udp://HOST:PORT`` (``udp://[::1]:PORT`` for IPv6) → ``(host, port)``.

    Raises :class:`~cobot3d.errors.ConfigError` naming the rule when it is malformed.
    """
    rule = "expected udp://HOST:PORT with PORT in 0…65535"
    if not url.startswith("udp://"):
        raise ConfigError(f"telemetry address {url!r}: {rule}", key="telemetry")
    rest = url[len("udp://") :]
    host, sep, port_text = rest.rpartition(":")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not sep or not host or not port_text.isdigit() or int(port_text) > 65535:
        raise ConfigError(f"telemetry address {url!r}: {rule}", key="telemetry")
    return host, int(port_text)


def _family(address: Address) -> socket.AddressFamily:
    infos = socket.getaddrinfo(address[0], address[1], type=socket.SOCK_DGRAM)
    return infos[0][0]


def _jsonable(value: Any) -> Any:
    """Enums by name, tuples as lists, NaN/inf as None (strict JSON)."""
    if isinstance(value, Enum):
        return value.name
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, tuple | list):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    return value


def _encode(message: dict[str, Any]) -> bytes:
    return json.dumps(message, separators=(",", ":"), allow_nan=False).encode()


class TelemetryCommand(NamedTuple):
    """A command received by the publisher: ``kind`` in :data:`COMMANDS`.

    ``mode`` is set for ``kind == "mode"``; ``sender`` is the address it came from;
    ``target`` for ``kind == "push"``: the point dragged to in {B} (m, converted from the
    message's mm), or None (let go).
    """

    kind: str
    mode: Mode | None
    sender: Address
    target: tuple[float, float, float] | None = None


class TelemetryPublisher:
    """Binds ``address`` (loopback by default; port 0: any free port) and serves telemetry.

    ``rate_hz`` decimates :meth:`publish`; at most ``max_subscribers`` are kept (the
    oldest is dropped for a new one). ``accept_push``: whether ``push`` commands are
    taken (else each is answered with an error naming why: ``push_refusal``).
    """

    def __init__(
        self,
        address: Address = ("127.0.0.1", 0),
        rate_hz: float = 50.0,
        *,
        max_subscribers: int = 8,
        accept_push: bool = False,
        push_refusal: str = "this run does not accept pushes",
    ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ConfigError(f"telemetry rate_hz = {rate_hz!r}: must be > 0", key="rate_hz")
        if not (isinstance(max_subscribers, int) and max_subscribers >= 1):
            raise ConfigError(
                f"telemetry max_subscribers = {max_subscribers!r}: must be an integer >= 1",
                key="max_subscribers",
            )
        self._requested = address
        self._interval = 1.0 / rate_hz
        self._rate_hz = float(rate_hz)
        self._max_subscribers = max_subscribers
        self._accept_push, self._push_refusal = accept_push, push_refusal
        self._sock: socket.socket | None = None
        self._subscribers: dict[Address, None] = {}  # insertion-ordered set
        self._pending: list[TelemetryCommand] = []
        self._buf = bytearray(_MAX_DATAGRAM)
        self._next_t = -math.inf
        self._seq = 0

    # lifecycle -------------------------------------------------------------------------
    def open(self) -> TelemetryPublisher:
        """Bind the socket (non-blocking). Idempotent; returns self."""
        if self._sock is None:
            sock = socket.socket(_family(self._requested), socket.SOCK_DGRAM)
            try:
                sock.setblocking(False)
                sock.bind(self._requested)
            except OSError:
                sock.close()
                raise
            self._sock = sock
        return self

    def close(self) -> None:
        """Close the socket; forget the subscribers. Idempotent."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        self._subscribers.clear()

    def __enter__(self) -> TelemetryPublisher:
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def _socket(self) -> socket.socket:
        if self._sock is None:
            raise RuntimeError("TelemetryPublisher is not open: call open() first")
        return self._sock

    # properties ------------------------------------------------------------------------
    @property
    def address(self) -> Address:
        """The bound address (the actual port when 0 was asked for)."""
        name = self._socket().getsockname()
        return str(name[0]), int(name[1])

    @property
    def subscribers(self) -> tuple[Address, ...]:
        """The subscribers' addresses, oldest first."""
        return tuple(self._subscribers)

    @property
    def seq(self) -> int:
        """The sequence number the next state will carry."""
        return self._seq

    # traffic ---------------------------------------------------------------------------
    def _reply(self, address: Address, message: dict[str, Any]) -> None:
        try:
            self._socket().sendto(_encode(message), address)
        except OSError:
            self._subscribers.pop(address, None)

    def _handle(self, data: bytes, sender: Address) -> None:
        text = data.decode("utf-8", errors="replace").strip()
        if text in ("subscribe", "unsubscribe"):
            message: Any = {"cmd": text}
        else:
            try:
                message = json.loads(text)
            except ValueError:
                self._reply(sender, {"type": "error", "error": "not a JSON object"})
                return
        if not isinstance(message, dict) or not isinstance(message.get("cmd"), str):
            self._reply(sender, {"type": "error", "error": 'expected {"cmd": ...}'})
            return
        cmd = message["cmd"]
        if cmd == "subscribe":
            self._subscribers.pop(sender, None)
            self._subscribers[sender] = None
            while len(self._subscribers) > self._max_subscribers:
                del self._subscribers[next(iter(self._subscribers))]
            self._reply(sender, {"type": "subscribed", "rate_hz": self._rate_hz})
            return
        if cmd == "unsubscribe":
            self._subscribers.pop(sender, None)
            self._reply(sender, {"type": "unsubscribed"})
            return
        if cmd not in COMMANDS:
            known = ", ".join(("subscribe", "unsubscribe", *COMMANDS))
            self._reply(sender, {"type": "error", "error": f"unknown cmd {cmd!r} ({known})"})
            return
        mode: Mode | None = None
        if cmd == "mode":
            raw = message.get("mode")
            try:
                if isinstance(raw, str):
                    mode = Mode[raw.upper()]
                elif isinstance(raw, int) and not isinstance(raw, bool):
                    mode = Mode(raw)
            except (KeyError, ValueError):
                mode = None
            if mode is None:
                names = ", ".join(m.name for m in Mode)
                self._reply(sender, {"type": "error", "error": f"mode {raw!r}: one of {names}"})
                return
        target: tuple[float, float, float] | None = None
        if cmd == "push":
            if not self._accept_push:
                self._reply(sender, {"type": "error", "error": f"push: {self._push_refusal}"})
                return
            raw = message.get("target_mm", "missing")
            if raw is not None:
                ok = (
                    isinstance(raw, list)
                    and len(raw) == 3
                    and all(
                        isinstance(v, int | float)
                        and not isinstance(v, bool)
                        and math.isfinite(v)
                        and abs(v) <= PUSH_LIMIT_MM
                        for v in raw
                    )
                )
                if not ok:
                    self._reply(
                        sender,
                        {
                            "type": "error",
                            "error": f"push target_mm = {raw!r}: expected [x, y, z] in mm "
                            f"(finite, |each| <= {PUSH_LIMIT_MM:g}) or null (let go)",
                        },
                    )
                    return
                target = (raw[0] * 1e-3, raw[1] * 1e-3, raw[2] * 1e-3)
        if len(self._pending) >= _MAX_PENDING:
            self._reply(sender, {"type": "error", "error": "command queue full"})
            return
        self._pending.append(TelemetryCommand(cmd, mode, sender, target))
        self._reply(sender, {"type": "ack", "cmd": cmd})

    def _drain(self, timeout: float = 0.0) -> None:
        sock = self._socket()
        if timeout > 0.0:
            select.select([sock], [], [], timeout)
        buf = self._buf
        for _ in range(_MAX_DRAIN):
            try:
                n, sender = sock.recvfrom_into(buf)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. an ICMP error reported on the socket: skip it
                continue
            self._handle(bytes(buf[:n]), (str(sender[0]), int(sender[1])))

    def poll_commands(self, timeout: float = 0.0) -> list[TelemetryCommand]:
        """Read what has arrived (subscriptions included); the commands, oldest first.

        Non-blocking by default; ``timeout`` > 0 waits up to that long for a datagram.
        """
        self._drain(timeout)
        out, self._pending = self._pending, []
        return out

    def publish(self, state: dict[str, Any], t: float | None = None, force: bool = False) -> bool:
        """Send ``state`` (plus ``type`` and ``seq``) to every subscriber, decimated.

        ``t``: the owner's time (s; default ``time.monotonic()``); a state is sent when
        ``1 / rate_hz`` has passed since the last one sent, or when ``force``. Incoming
        datagrams are read first (commands wait for :meth:`poll_commands`). Returns
        whether the state was sent (also to no subscriber).
        """
        now = time.monotonic() if t is None else t
        if not force and now < self._next_t:
            return False
        self._drain()
        # keep the grid while on time; restart it from now when behind (no burst) or forced
        nxt = self._next_t + self._interval
        self._next_t = nxt if (not force and now < nxt) else now + self._interval
        message = {"type": "state", "seq": self._seq, **_jsonable(state)}
        data = _encode(message)
        self._seq += 1
        sock = self._socket()
        for address in tuple(self._subscribers):
            try:
                sock.sendto(data, address)
            except (BlockingIOError, InterruptedError):
                pass  # a full send buffer drops this state for this subscriber
            except OSError:
                self._subscribers.pop(address, None)
        return True


class TelemetryClient:
    """The subscriber end: subscribe to a publisher at ``address``, read states, command.

    Binds an ephemeral port on loopback (or ``bind``) when opened.
    """

    def __init__(self, address: Address, *, bind: Address | None = None) -> None:
        self._target = address
        self._bind = bind
        self._sock: socket.socket | None = None

    def open(self) -> TelemetryClient:
        """Bind the client's socket. Idempotent; returns self."""
        if self._sock is None:
            family = _family(self._target)
            local = self._bind or (("::1" if family == socket.AF_INET6 else "127.0.0.1"), 0)
            sock = socket.socket(family, socket.SOCK_DGRAM)
            try:
                sock.bind(local)
            except OSError:
                sock.close()
                raise
            self._sock = sock
        return self

    def close(self) -> None:
        """Close the socket. Idempotent."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self) -> TelemetryClient:
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def _socket(self) -> socket.socket:
        if self._sock is None:
            raise RuntimeError("TelemetryClient is not open: call open() first")
        return self._sock

    @property
    def address(self) -> Address:
        """The client's own bound address."""
        name = self._socket().getsockname()
        return str(name[0]), int(name[1])

    def send(self, message: dict[str, Any]) -> None:
        """Send one JSON datagram to the publisher."""
        self._socket().sendto(_encode(message), self._target)

    def subscribe(self) -> None:
        """Ask for the state stream (the reply ``subscribed`` comes once it is polled)."""
        self.send({"cmd": "subscribe"})

    def unsubscribe(self) -> None:
        """Stop the state stream."""
        self.send({"cmd": "unsubscribe"})

    def command(self, kind: str, mode: str | int | None = None) -> None:
        """Send a command: ``"mode"`` (with ``mode``), ``"rearm"`` or ``"stop"``."""
        if kind not in COMMANDS or kind == "push":
            allowed = ", ".join(c for c in COMMANDS if c != "push")
            raise ValueError(f"command {kind!r}: must be one of {allowed} (push: push())")
        if (kind == "mode") != (mode is not None):
            raise ValueError("a mode is given with, and only with, the 'mode' command")
        message: dict[str, Any] = {"cmd": kind}
        if mode is not None:
            message["mode"] = mode
        self.send(message)

    def push(self, target_m: tuple[float, float, float] | None) -> None:
        """Drag the handle toward ``target_m`` ({B}, m; sent in mm), or let go (None)."""
        if target_m is None:
            self.send({"cmd": "push", "target_mm": None})
            return
        mm = [float(v) * 1e3 for v in target_m]
        if len(mm) != 3 or not all(math.isfinite(v) for v in mm):
            raise ValueError(f"push target {target_m!r}: expected three finite numbers (m)")
        self.send({"cmd": "push", "target_mm": mm})

    def receive(self, timeout: float = 1.0) -> dict[str, Any] | None:
        """The next datagram from the publisher, decoded (None after ``timeout`` s).

        Undecodable datagrams are skipped.
        """
        sock = self._socket()
        deadline = time.monotonic() + timeout
        while True:
            remaining = deadline - time.monotonic()
            ready, _, _ = select.select([sock], [], [], max(remaining, 0.0))
            if not ready:
                return None
            data, _sender = sock.recvfrom(65535)
            try:
                message = json.loads(data)
            except ValueError:
                continue
            if isinstance(message, dict):
                return message

    def receive_state(self, timeout: float = 1.0) -> dict[str, Any] | None:
        """The next ``state`` message (replies skipped); None after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while True:
            message = self.receive(max(deadline - time.monotonic(), 0.0))
            if message is None or message.get("type") == "state":
                return message
