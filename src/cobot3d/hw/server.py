"""The plant side of the robot link: a UDP server in front of any :class:`RobotIO`.

``cobot3d plant --listen HOST:PORT`` runs one: a separate process that plays the robot for
a runner (``cobot3d run --io udp://HOST:PORT``), exactly as a motor board would. The
exchange (``docs/protocol.md``):

1. CONFIGURE → the server builds ``make_io(config)``, calls ``configure()`` and
   ``activate()`` and answers CONFIGURE_ACK (OK, or the error and its message).
2. One COMMAND → SAMPLE per control period. The runner is the clock master: the server
   applies each command (NORMAL → ``io.write``; SAFE_LOCK / SAFE_HOLD → ``io.safe_state``;
   REARM → ``io.rearm``; HOME → ``io.home``; …), then answers ``io.read()`` and the
   applied command. Corrupted, duplicated, out-of-order and foreign commands are dropped
   and counted (:class:`ServerStats`).
3. No valid command for ``command_timeout_s`` (default 50 ms) → the server puts the robot
   in its own safe state (``safe_kind``, LOCK by default) and reports
   :attr:`SampleStatus.SAFE_STATE` in every sample until an explicit REARM.
4. STOP ends the session (deactivate, close); a new CONFIGURE starts a new one.

The waits are socket timeouts (no busy loop); the per-packet path reuses pre-allocated
buffers (``recvfrom_into``, ``pack_into``).
"""

from __future__ import annotations

import gc
import json
import logging
import socket
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from time import monotonic, perf_counter
from types import TracebackType
from typing import Any

from cobot3d.hw.base import RobotIO, SampleStatus
from cobot3d.hw.protocol import (
    CONFIG_VERSION,
    MAX_PACKET_SIZE,
    PROTOCOL_VERSION,
    SAMPLE_SIZE,
    AckCode,
    CommandCode,
    CommandPacket,
    ConfigurePacket,
    ProtocolError,
    pack_configure_ack,
    pack_sample_into,
    unpack,
    unpack_command,
    unpack_header,
)
from cobot3d.types import RawSample, SafeState, SteeringCommand

__all__ = ["PlantServer", "ServerStats"]

_log = logging.getLogger(__name__)

_NORMAL = int(CommandCode.NORMAL)
_SAFE_LOCK = int(CommandCode.SAFE_LOCK)
_SAFE_HOLD = int(CommandCode.SAFE_HOLD)
_REARM = int(CommandCode.REARM)
_HOME = int(CommandCode.HOME)
_STOP = int(CommandCode.STOP)
_POLL = int(CommandCode.POLL)
_ACTIVATE = int(CommandCode.ACTIVATE)
_DEACTIVATE = int(CommandCode.DEACTIVATE)
_SAFE_BIT = int(SampleStatus.SAFE_STATE)
_FAULT_BIT = int(SampleStatus.FAULT)
_ZERO_COMMAND = SteeringCommand((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
_ZERO_SAMPLE = RawSample(0.0, 0, (0, 0, 0), (0, 0, 0), (0.0, 0.0, 0.0), 0)

MakeIO = Callable[[dict[str, Any]], RobotIO]


@dataclass(slots=True)
class ServerStats:
    """What a :class:`PlantServer` has done (counts since it was built).

    ``dropped`` counts the datagrams not acted upon, by reason: a :class:`ProtocolError`
    kind (``crc``, ``magic``, ``version``, ``size``, ``type``, ``payload``), or
    ``duplicate`` / ``out_of_order`` (a COMMAND whose seq does not exceed the last
    accepted one), ``foreign`` (a COMMAND from another address than the session's
    runner), ``no_session`` (a COMMAND outside a session; answered NO_SESSION),
    ``configure_repeat`` (a retransmitted CONFIGURE, answered with the same ACK).
    """

    sessions: int = 0  #: sessions started (CONFIGURE accepted)
    configure_errors: int = 0  #: CONFIGUREs refused
    commands: int = 0  #: valid COMMANDs applied (each answered by a SAMPLE)
    safe_trips: int = 0  #: command timeouts that put the robot in its own safe state
    io_errors: int = 0  #: exceptions raised by the RobotIO (reported as FAULT)
    dropped: dict[str, int] = field(default_factory=dict)

    def dropped_total(self) -> int:
        """All datagrams dropped, whatever the reason."""
        return sum(self.dropped.values())


class PlantServer:
    """A UDP plant: answers a runner's COMMANDs with a :class:`RobotIO`'s samples.

    ``listen``: the (host, port) to bind (loopback by default in the CLI; port 0 = any
    free port, see :meth:`open`). ``make_io(config)`` builds the robot from the runner's
    JSON configuration (an object); a ``ValueError`` (``ConfigError``) it raises is sent
    back as CONFIG_ERROR with its message. ``command_timeout_s``: time without a valid
    COMMAND after which the server enters ``safe_kind``. The constructor touches no
    socket.
    """

    def __init__(
        self,
        listen: tuple[str, int],
        make_io: MakeIO,
        command_timeout_s: float = 0.05,
        *,
        safe_kind: SafeState = SafeState.LOCK,
        version: int = PROTOCOL_VERSION,
        config_versions: tuple[int, ...] = (CONFIG_VERSION,),
        poll_s: float = 0.05,
    ) -> None:
        if not (isinstance(command_timeout_s, float | int) and 0 < command_timeout_s <= 10):
            raise ValueError(f"command_timeout_s = {command_timeout_s!r}: must be in (0, 10] s")
        if safe_kind not in (SafeState.LOCK, SafeState.HOLD):
            raise ValueError(f"safe_kind = {safe_kind!r}: must be SafeState.LOCK or HOLD")
        if not 0 < poll_s <= 1:
            raise ValueError(f"poll_s = {poll_s!r}: must be in (0, 1] s")
        self.listen = (str(listen[0]), int(listen[1]))
        self.make_io = make_io
        self.command_timeout_s = float(command_timeout_s)
        self.safe_kind = safe_kind
        self.version = version
        self.config_versions = tuple(config_versions)
        self.poll_s = float(poll_s)
        self.stats = ServerStats()
        self._sock: socket.socket | None = None
        self._rx = bytearray(MAX_PACKET_SIZE + 1)
        self._rxv = memoryview(self._rx)
        self._tx = bytearray(SAMPLE_SIZE)
        self._out_seq = 0
        self._sessions_ended = 0
        self._last_configure: tuple[tuple[Any, int, int, str], AckCode, str] | None = None
        # the session
        self._io: RobotIO | None = None
        self._peer: Any = None
        self._last_cmd_seq = 0
        self._deadline = 0.0
        self._watch = False
        self._safe = SafeState.NONE
        self._fault_bits = 0
        self._home: tuple[int, int, int] = (0, 0, 0)
        self._applied = _ZERO_COMMAND
        self._last_sample = _ZERO_SAMPLE

    # ---- lifecycle ---------------------------------------------------------------------

    def open(self) -> tuple[str, int]:
        """Bind the UDP socket (idempotent); return the bound address (the real port when
        ``listen`` asked for port 0)."""
        if self._sock is None:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                sock.bind(self.listen)
            except OSError:
                sock.close()
                raise
            self._sock = sock
        host, port = self._sock.getsockname()[:2]
        return (str(host), int(port))

    @property
    def address(self) -> tuple[str, int] | None:
        """The bound (host, port), or None before :meth:`open`."""
        if self._sock is None:
            return None
        host, port = self._sock.getsockname()[:2]
        return (str(host), int(port))

    @property
    def in_session(self) -> bool:
        """True between an accepted CONFIGURE and the session's end."""
        return self._io is not None

    def close(self) -> None:
        """End the session (deactivate and close its RobotIO) and close the socket.
        Idempotent."""
        self._end_session()
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self) -> PlantServer:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def serve_forever(self, stop_event: threading.Event | None = None) -> ServerStats:
        """Serve until ``stop_event`` is set (checked every ``poll_s``; forever if None)."""
        return self.serve(stop_event=stop_event)

    def serve(
        self,
        max_seconds: float | None = None,
        *,
        stop_event: threading.Event | None = None,
        max_sessions: int | None = None,
    ) -> ServerStats:
        """Bind (if not yet), then answer packets until ``max_seconds`` have passed,
        ``stop_event`` is set, or ``max_sessions`` sessions have ended (STOP or replaced);
        None = no such limit. Ends the session and closes the socket on return."""
        sock = self._sock
        if sock is None:
            self.open()
            sock = self._sock
        assert sock is not None
        end = None if max_seconds is None else monotonic() + max_seconds
        current = -1.0
        rx = self._rx
        try:
            while True:
                if stop_event is not None and stop_event.is_set():
                    break
                if max_sessions is not None and self._sessions_ended >= max_sessions:
                    break
                now = monotonic()
                wait = self.poll_s
                if end is not None:
                    if now >= end:
                        break
                    wait = min(wait, end - now)
                if self._watch:
                    left = self._deadline - now
                    if left <= 0.0:
                        self._trip()
                        continue
                    wait = min(wait, left)
                if abs(current - wait) > 1e-3:  # a trip ≤ 1 ms late; one syscall less
                    sock.settimeout(wait)
                    current = wait
                try:
                    n, addr = sock.recvfrom_into(rx)
                except TimeoutError:
                    continue
                except OSError as e:  # e.g. an ICMP error reported on some platforms
                    _log.debug("recvfrom: %s", e)
                    continue
                self._handle(sock, n, addr)
        finally:
            self.close()
        return self.stats

    # ---- packets -----------------------------------------------------------------------

    def _drop(self, reason: str) -> None:
        d = self.stats.dropped
        d[reason] = d.get(reason, 0) + 1

    def _next_seq(self) -> int:
        self._out_seq = seq = (self._out_seq + 1) & 0xFFFFFFFF
        return seq

    def _handle(self, sock: socket.socket, n: int, addr: Any) -> None:
        view = self._rxv[:n]
        if n > MAX_PACKET_SIZE:
            self._drop("size")
            return
        try:
            pkt = (
                unpack_command(view, self.version)
                if self._io is not None
                else unpack(view, self.version)
            )
        except ProtocolError as e:
            if self._io is not None and e.kind == "type":  # not a COMMAND: try the others
                try:
                    pkt = unpack(view, self.version)
                except ProtocolError as e2:
                    self._refuse(sock, view, addr, e2)
                    return
            else:
                self._refuse(sock, view, addr, e)
                return
        if isinstance(pkt, CommandPacket):
            self._on_command(sock, pkt, addr)
        elif isinstance(pkt, ConfigurePacket):
            self._on_configure(sock, pkt, addr)
        else:  # an ACK or a SAMPLE sent to the plant
            self._drop("type")

    def _refuse(self, sock: socket.socket, view: memoryview, addr: Any, e: ProtocolError) -> None:
        """Drop an invalid packet; answer a CONFIGURE of another version with VERSION."""
        self._drop(e.kind)
        if e.kind == "version":
            h = unpack_header(view)
            if h.type == 1:  # CONFIGURE in any version
                message = (
                    f"protocol version {h.version} is not supported: the plant speaks "
                    f"version {self.version}"
                )
                ack = pack_configure_ack(
                    self._next_seq(),
                    perf_counter(),
                    h.seq,
                    h.t_send,
                    AckCode.VERSION,
                    message,
                    version=self.version,
                )
                sock.sendto(ack, addr)

    def _on_configure(self, sock: socket.socket, pkt: ConfigurePacket, addr: Any) -> None:
        key = (addr, pkt.seq, pkt.config_version, pkt.config_json)
        last = self._last_configure
        if last is not None and last[0] == key:  # a retransmission: the same answer
            self._drop("configure_repeat")
            code, message = last[1], last[2]
        else:
            self._end_session()
            code, message = self._start_session(pkt, addr)
            self._last_configure = (key, code, message)
            if code != AckCode.OK:
                self.stats.configure_errors += 1
                _log.warning("configuration refused (%s): %s", code.name, message)
        ack = pack_configure_ack(
            self._next_seq(),
            perf_counter(),
            pkt.seq,
            pkt.t_send,
            code,
            message,
            pkt.config_version,
            version=self.version,
        )
        sock.sendto(ack, addr)

    def _start_session(self, pkt: ConfigurePacket, addr: Any) -> tuple[AckCode, str]:
        if pkt.config_version not in self.config_versions:
            return AckCode.VERSION, (
                f"configuration version {pkt.config_version} is not supported: the plant "
                f"accepts {list(self.config_versions)}"
            )
        try:
            config = json.loads(pkt.config_json)
        except ValueError as e:
            return AckCode.CONFIG_ERROR, f"configuration is not valid JSON: {e}"
        if not isinstance(config, dict):
            return AckCode.CONFIG_ERROR, "configuration must be a JSON object"
        io: RobotIO | None = None
        try:
            io = self.make_io(config)
            io.configure()
            io.activate()
        except Exception as e:  # a process boundary: the runner gets the message
            if io is not None:
                self._close_io(io)
            if isinstance(e, ValueError):
                return AckCode.CONFIG_ERROR, str(e)
            _log.exception("building the robot failed")
            return AckCode.INTERNAL, f"{type(e).__name__}: {e}"
        self._io = io
        self._peer = addr
        self._last_cmd_seq = pkt.seq
        # the robot is built: collect once and freeze the survivors, so that the session's
        # own collections scan only what it allocates (a full collection of a process with
        # numpy and scipy loaded takes ~10 ms: a period's answer would miss its deadline)
        gc.collect()
        gc.freeze()
        self._deadline = monotonic() + self.command_timeout_s
        self._watch = True
        self._safe = SafeState.NONE
        self._fault_bits = 0
        self._home = (0, 0, 0)
        self._applied = _ZERO_COMMAND
        self._last_sample = _ZERO_SAMPLE
        self.stats.sessions += 1
        _log.info("session %d started for %s", self.stats.sessions, addr)
        return AckCode.OK, "configured"

    def _on_command(self, sock: socket.socket, pkt: CommandPacket, addr: Any) -> None:
        io = self._io
        if io is None:
            self._drop("no_session")
            ack = pack_configure_ack(
                self._next_seq(),
                perf_counter(),
                pkt.seq,
                pkt.t_send,
                AckCode.NO_SESSION,
                "no session: send CONFIGURE first",
                version=self.version,
            )
            sock.sendto(ack, addr)
            return
        if addr != self._peer:
            self._drop("foreign")
            return
        seq = pkt.seq
        if seq <= self._last_cmd_seq:
            self._drop("duplicate" if seq == self._last_cmd_seq else "out_of_order")
            return
        self._last_cmd_seq = seq
        self._deadline = monotonic() + self.command_timeout_s
        self._watch = True
        self.stats.commands += 1
        code = pkt.code
        tx = self._tx
        try:
            if code == _NORMAL:
                self._applied = io.write(pkt.command)
            elif code == _POLL:
                pass
            elif code == _SAFE_LOCK:
                io.safe_state(SafeState.LOCK)
                self._safe = SafeState.LOCK
            elif code == _SAFE_HOLD:
                io.safe_state(SafeState.HOLD)
                self._safe = SafeState.HOLD
            elif code == _REARM:
                io.rearm()
                self._safe = SafeState.NONE
                self._fault_bits = 0
            elif code == _HOME:
                h0, h1, h2 = io.home()
                self._home = (int(h0), int(h1), int(h2))
            elif code == _ACTIVATE:
                io.activate()
            elif code == _DEACTIVATE:
                io.deactivate()
            sample = io.read()
            status = sample.status | self._fault_bits | (_SAFE_BIT if self._safe else 0)
            if status != sample.status:
                sample = sample._replace(status=status)
            pack_sample_into(
                tx,
                self._next_seq(),
                perf_counter(),
                seq,
                pkt.t_send,
                code,
                sample,
                self._applied,
                self._home,
                self.version,
            )
            self._last_sample = sample
        except Exception as e:  # the robot failed: report FAULT, never die
            self._io_error(io, e)
            self._pack_fault(io, seq, pkt.t_send, code)
        sock.sendto(tx, addr)
        if code == _STOP:
            _log.info("session ended by STOP")
            self._end_session()  # (a late copy of its CONFIGURE is still only answered)

    def _pack_fault(self, io: RobotIO, echo_seq: int, echo_t: float, code: int) -> None:
        """The answer when the robot raised: a fresh sample if it still reads, else the
        last good one; FAULT | SAFE_STATE set."""
        bits = self._fault_bits | _SAFE_BIT
        last = self._last_sample
        try:
            last = io.read()
        except Exception as e:
            self.stats.io_errors += 1
            _log.debug("read after a fault failed too: %s: %s", type(e).__name__, e)
        try:
            pack_sample_into(
                self._tx,
                self._next_seq(),
                perf_counter(),
                echo_seq,
                echo_t,
                code,
                last._replace(status=last.status | bits),
                self._applied,
                self._home,
                self.version,
            )
        except Exception:  # what the robot returned does not even pack
            self._applied = _ZERO_COMMAND
            pack_sample_into(
                self._tx,
                self._next_seq(),
                perf_counter(),
                echo_seq,
                echo_t,
                code,
                _ZERO_SAMPLE._replace(status=bits),
                _ZERO_COMMAND,
                (0, 0, 0),
                self.version,
            )

    # ---- safety ------------------------------------------------------------------------

    def _trip(self) -> None:
        """No valid command for command_timeout_s: enter the plant's own safe state."""
        self._watch = False
        io = self._io
        if io is None:
            return
        self.stats.safe_trips += 1
        _log.warning(
            "no valid command for %.0f ms: safe state %s",
            self.command_timeout_s * 1e3,
            self.safe_kind.name,
        )
        if self._safe != self.safe_kind:
            try:
                io.safe_state(self.safe_kind)
            except Exception as e:
                self._io_error(io, e, enter_safe=False)
        self._safe = self.safe_kind

    def _io_error(self, io: RobotIO, e: Exception, enter_safe: bool = True) -> None:
        self.stats.io_errors += 1
        if not self._fault_bits:
            _log.error("the robot raised %s: %s (FAULT reported)", type(e).__name__, e)
        self._fault_bits = _FAULT_BIT
        if enter_safe and self._safe == SafeState.NONE:
            try:
                io.safe_state(self.safe_kind)
            except Exception as e2:
                _log.error("safe_state failed too: %s: %s", type(e2).__name__, e2)
            self._safe = self.safe_kind

    def _close_io(self, io: RobotIO) -> None:
        for step in (io.deactivate, io.close):
            try:
                step()
            except Exception as e:
                _log.error("%s failed: %s: %s", step.__name__, type(e).__name__, e)

    def _end_session(self) -> None:
        io = self._io
        if io is None:
            return
        self._io = None
        self._watch = False
        self._peer = None
        self._sessions_ended += 1
        self._close_io(io)
        gc.unfreeze()  # the session's robot may go: a new session freezes its own
