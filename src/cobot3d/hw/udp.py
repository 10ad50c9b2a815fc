"""The runner side of the robot link: a :class:`RobotIO` whose robot is a plant reached
over UDP (``cobot3d run --io udp://HOST:PORT``; the plant: ``cobot3d plant`` or a motor
board speaking ``docs/protocol.md``).

The runner is the clock master: each :meth:`UdpRobotIO.write` sends one COMMAND and waits,
at most ``timeout_s``, for the SAMPLE that echoes it; the plant advances one period per
NORMAL command. Anything else raises :class:`LinkFault` (caught by the runtime watchdog):
no answer → ``"timeout"``; only answers to older commands → ``"stale"``; a packet failing
its checks → ``"corrupt"``; a sample sequence number that does not increase →
``"duplicate"`` / ``"out_of_order"``. A returned value is never NaN: the protocol rejects
non-finite samples. The link stays usable after a fault (the next write starts afresh), so
the watchdog can still send SAFE_LOCK; the plant locks itself anyway after its own timeout.
"""

from __future__ import annotations

import contextlib
import json
import math
import socket
import time
from array import array
from collections.abc import Mapping
from time import perf_counter
from types import TracebackType
from typing import TYPE_CHECKING, Any, NamedTuple

from cobot3d.errors import ConfigError
from cobot3d.hw.base import RobotIO, SampleStatus
from cobot3d.hw.protocol import (
    COMMAND_SIZE,
    CONFIG_VERSION,
    CONFIGURE_ACK_SIZE,
    LINK_FAULT_KINDS,
    MAX_CONFIG_BYTES,
    PROTOCOL_VERSION,
    SAMPLE_SIZE,
    AckCode,
    CommandCode,
    LinkFault,
    ProtocolError,
    SamplePacket,
    pack_command_into,
    pack_configure,
    unpack_configure_ack,
    unpack_sample,
)
from cobot3d.types import RawSample, SafeState, SteeringCommand, Vec3

__all__ = ["LinkStats", "UdpRobotIO", "parse_udp_address"]

_NORMAL = int(CommandCode.NORMAL)
_FAULT = int(SampleStatus.FAULT)
_ZERO3: Vec3 = (0.0, 0.0, 0.0)
_RX_SIZE = 2048  # larger than any packet a plant sends (an oversize datagram is corrupt)
_MAX_SEQ = 0xFFFFFFFF


def parse_udp_address(text: str) -> tuple[str, int]:
    """``"udp://HOST:PORT"`` (or ``"HOST:PORT"``) → ``(HOST, PORT)``; a ConfigError names
    the value and the rule otherwise."""
    rest = text[len("udp://") :] if text.startswith("udp://") else text
    host, sep, port = rest.rpartition(":")
    if not sep or not host or "/" in rest or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError(f"address {text!r}: must be udp://HOST:PORT with PORT in 1..65535")
    return host, int(port)


class LinkStats(NamedTuple):
    """The link's statistics: round-trip times (s) over the last exchanges kept, and the
    count of each :class:`LinkFault` kind (``stale`` and ``duplicate`` also count the
    answers discarded without raising)."""

    exchanges: int
    rtt_count: int
    rtt_median_s: float
    rtt_p99_s: float
    rtt_max_s: float
    faults: dict[str, int]


class UdpRobotIO:
    """A robot behind the UDP link (the :class:`RobotIO` lifecycle, as the client).

    ``address``: the plant's (host, port). ``config``: the JSON-serialisable configuration
    sent in CONFIGURE (the plant builds its robot from it; a refusal raises ConfigError
    with the plant's message). ``timeout_s``: the deadline of each exchange.
    ``version`` / ``config_version``: the protocol and configuration versions spoken.
    ``configure_timeout_s`` × ``configure_tries``: how long CONFIGURE is retried (building
    the plant's robot may take a while). ``rtt_history``: how many round-trip times are
    kept (a preallocated ring). The constructor touches no socket; it encodes the
    configuration (ConfigError if it is not JSON or too large).
    """

    def __init__(
        self,
        address: tuple[str, int],
        config: Mapping[str, Any],
        timeout_s: float = 0.02,
        *,
        version: int = PROTOCOL_VERSION,
        config_version: int = CONFIG_VERSION,
        configure_timeout_s: float = 0.5,
        configure_tries: int = 4,
        rtt_history: int = 10_000,
    ) -> None:
        for name, value in (("timeout_s", timeout_s), ("configure_timeout_s", configure_timeout_s)):
            if not (isinstance(value, float | int) and math.isfinite(value) and 0 < value <= 10):
                raise ConfigError(f"{name} = {value!r}: must be in (0, 10] s", key=name)
        if not (isinstance(configure_tries, int) and 1 <= configure_tries <= 100):
            raise ConfigError(f"configure_tries = {configure_tries!r}: must be in 1..100")
        if not (isinstance(rtt_history, int) and 1 <= rtt_history <= 10_000_000):
            raise ConfigError(f"rtt_history = {rtt_history!r}: must be in 1..10000000")
        try:
            text = json.dumps(dict(config), allow_nan=False, separators=(",", ":"))
        except (TypeError, ValueError) as e:
            raise ConfigError(f"robot link configuration is not JSON-serialisable: {e}") from None
        raw = text.encode("utf-8")
        if len(raw) > MAX_CONFIG_BYTES:
            raise ConfigError(
                f"robot link configuration of {len(raw)} bytes: at most {MAX_CONFIG_BYTES}"
            )
        self.address = (str(address[0]), int(address[1]))
        self.timeout_s = float(timeout_s)
        self.version = version
        self.config_version = config_version
        self.configure_timeout_s = float(configure_timeout_s)
        self.configure_tries = configure_tries
        self._config_json = raw
        self._sock: socket.socket | None = None
        self._configured = False
        self._deactivated = False
        self._timeout_dirty = False
        self._seq = 0
        self._last_echo = 0
        self._last_sample_seq = -1
        self._sample: RawSample | None = None
        self._applied = SteeringCommand(_ZERO3, _ZERO3)
        self._home: tuple[int, int, int] = (0, 0, 0)
        self._tx = bytearray(COMMAND_SIZE)
        self._rx = bytearray(_RX_SIZE)
        self._rxv = memoryview(self._rx)
        self._rtt = array("d", bytes(8 * rtt_history))
        self._rtt_i = 0
        self._exchanges = 0
        self._faults = dict.fromkeys(LINK_FAULT_KINDS, 0)

    # ---- RobotIO -----------------------------------------------------------------------

    def configure(self) -> None:
        """Open the socket and exchange CONFIGURE / CONFIGURE_ACK (idempotent).

        Raises ConfigError (the plant refused the configuration; its message),
        LinkFault("version") (another protocol or configuration version) or
        LinkFault("timeout") (no answer after ``configure_tries`` tries).
        """
        if self._configured:
            return
        sock = self._sock
        if sock is None:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                sock.connect(self.address)
            except OSError as e:
                sock.close()
                raise self._fault("closed", f"cannot reach {self.address}: {e}") from None
            self._sock = sock
        seq = self._next_seq()
        rxv = self._rxv
        for _ in range(self.configure_tries):
            t0 = perf_counter()
            packet = pack_configure(
                seq, t0, self._config_json, self.config_version, version=self.version
            )
            deadline = t0 + self.configure_timeout_s
            with contextlib.suppress(ConnectionRefusedError):  # an ICMP error of a try
                sock.send(packet)
            while (remaining := deadline - perf_counter()) > 0:
                sock.settimeout(remaining)
                try:
                    n = sock.recv_into(self._rx)
                except TimeoutError:
                    break
                except ConnectionRefusedError:  # nobody listens (yet): wait out this try
                    time.sleep(max(0.0, deadline - perf_counter()))
                    break
                if n != CONFIGURE_ACK_SIZE:
                    self._faults["stale"] += 1  # e.g. a sample of an earlier session
                    continue
                try:
                    ack = unpack_configure_ack(rxv[:n], self.version)
                except ProtocolError as e:
                    if e.kind == "version":
                        raise self._fault("version", str(e)) from None
                    self._faults["corrupt"] += 1
                    continue
                if ack.echo_seq != seq:
                    self._faults["stale"] += 1
                    continue
                if ack.code == AckCode.OK:
                    self._on_configured(sock, seq)
                    return
                if ack.code == AckCode.VERSION:
                    raise self._fault("version", ack.message)
                if ack.code == AckCode.CONFIG_ERROR:  # the plant's message, as it is
                    raise ConfigError(ack.message)
                raise ConfigError(f"the plant failed to build its robot: {ack.message}")
        raise self._fault(
            "timeout",
            f"no CONFIGURE_ACK from {self.address[0]}:{self.address[1]} after "
            f"{self.configure_tries} tries of {self.configure_timeout_s:g} s",
        )

    def _on_configured(self, sock: socket.socket, seq: int) -> None:
        sock.settimeout(self.timeout_s)
        self._timeout_dirty = False
        self._configured = True
        self._deactivated = False
        self._last_echo = seq
        self._last_sample_seq = -1
        self._sample = None
        self._applied = SteeringCommand(_ZERO3, _ZERO3)
        self._home = (0, 0, 0)

    def activate(self) -> None:
        """The plant activates its robot on CONFIGURE: nothing to do, except after
        :meth:`deactivate` (then one ACTIVATE exchange)."""
        if not self._configured:
            raise self._fault("closed", "activate() before configure()")
        if self._deactivated:
            self._exchange(CommandCode.ACTIVATE, self._applied)
            self._deactivated = False

    def home(self) -> tuple[int, int, int]:
        """One HOME exchange; the plant's encoder offsets (counts) from its SAMPLE."""
        return self._exchange(CommandCode.HOME, self._applied).home_offsets

    def read(self) -> RawSample:
        """The sample of the last exchange (the one the last write produced); before any,
        one POLL exchange (nothing applied, the plant does not advance)."""
        sample = self._sample
        if sample is None:
            return self._exchange(CommandCode.POLL, self._applied).sample
        return sample

    def write(self, command: SteeringCommand) -> SteeringCommand:
        """One NORMAL exchange: send ``command``, return the command the plant applied
        (its next :meth:`read` returns the sample of this exchange). A non-finite
        command is never put on the wire: ``ValueError``."""
        (a1, a2, a3), (r1, r2, r3) = command
        if not math.isfinite(a1 + a2 + a3 + r1 + r2 + r3):
            raise ValueError(f"refusing to send a non-finite steering command {command!r}")
        return self._exchange(_NORMAL, command).applied

    def safe_state(self, kind: SafeState) -> None:
        """One SAFE_LOCK / SAFE_HOLD exchange. A LinkFault means the plant did not confirm
        (it enters its own safe state after its command timeout anyway)."""
        if kind == SafeState.LOCK:
            self._exchange(CommandCode.SAFE_LOCK, self._applied)
        elif kind == SafeState.HOLD:
            self._exchange(CommandCode.SAFE_HOLD, self._applied)
        else:
            raise ValueError(f"safe_state({kind!r}): must be SafeState.LOCK or HOLD")

    def rearm(self) -> None:
        """One REARM exchange: the plant leaves its safe state."""
        self._exchange(CommandCode.REARM, self._applied)

    def deactivate(self) -> None:
        """One DEACTIVATE exchange (no-op when not configured)."""
        if self._configured and not self._deactivated:
            self._exchange(CommandCode.DEACTIVATE, self._applied)
            self._deactivated = True

    def close(self) -> None:
        """Send STOP (best effort: one try, no error) and close the socket. Idempotent."""
        sock = self._sock
        if sock is None:
            return
        try:
            if self._configured:
                self._exchange(CommandCode.STOP, self._applied)
        except LinkFault:
            pass
        finally:
            self._configured = False
            self._sock = None
            sock.close()

    def __enter__(self) -> UdpRobotIO:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # ---- statistics --------------------------------------------------------------------

    @property
    def faults(self) -> dict[str, int]:
        """Counts of each LinkFault kind (a copy)."""
        return dict(self._faults)

    def round_trip_times(self) -> list[float]:
        """The last round-trip times kept (s), oldest first."""
        n, i, ring = len(self._rtt), self._rtt_i, self._rtt
        if self._exchanges < n:
            return list(ring[:i])
        return list(ring[i:]) + list(ring[:i])

    def stats(self) -> LinkStats:
        """Exchanges, round-trip median / p99 / max over the times kept, fault counts."""
        rtt = sorted(self.round_trip_times())
        k = len(rtt)
        if k == 0:
            return LinkStats(self._exchanges, 0, math.nan, math.nan, math.nan, self.faults)
        p99 = rtt[max(0, math.ceil(0.99 * k) - 1)]
        return LinkStats(self._exchanges, k, rtt[k // 2], p99, rtt[-1], self.faults)

    # ---- the exchange ------------------------------------------------------------------

    def _next_seq(self) -> int:
        seq = self._seq + 1
        if seq > _MAX_SEQ:
            raise self._fault("closed", "packet sequence numbers exhausted: reconnect")
        self._seq = seq
        return seq

    def _fault(self, kind: str, message: str) -> LinkFault:
        self._faults[kind] += 1
        return LinkFault(kind, message)

    def _exchange(self, code: int, command: SteeringCommand) -> SamplePacket:
        """Send one COMMAND, return the SAMPLE that echoes it (or raise LinkFault)."""
        sock = self._sock
        if sock is None or not self._configured:
            raise self._fault("closed", "the robot link is not configured")
        if self._timeout_dirty:
            sock.settimeout(self.timeout_s)
            self._timeout_dirty = False
        seq = self._next_seq()
        tx = self._tx
        t0 = perf_counter()
        pack_command_into(tx, seq, t0, code, command.steering, command.rates, self.version)
        try:
            sock.send(tx)
        except OSError as e:
            raise self._fault("closed", f"send failed: {e}") from None
        deadline = t0 + self.timeout_s
        discarded = 0
        rx, rxv = self._rx, self._rxv
        while True:
            try:
                n = sock.recv_into(rx)
            except TimeoutError:
                if discarded:
                    raise self._fault(
                        "stale",
                        f"only {discarded} answer(s) to older commands within "
                        f"{self.timeout_s * 1e3:g} ms",
                    ) from None
                raise self._fault(
                    "timeout", f"no answer to command {seq} within {self.timeout_s * 1e3:g} ms"
                ) from None
            except OSError as e:  # ConnectionRefusedError: nobody listens any more
                raise self._fault("closed", f"receive failed: {e}") from None
            if n == SAMPLE_SIZE:
                try:
                    pkt = unpack_sample(rxv[:n], self.version)
                except ProtocolError as e:
                    raise self._protocol_fault(e) from None
                echo = pkt.echo_seq
                if echo == seq:
                    # a NORMAL command advances the plant: a new sample; the others
                    # (POLL, HOME, SAFE_*, …) and a FAULT report may repeat the last one
                    sample, last = pkt.sample, self._last_sample_seq
                    sample_seq = sample.seq
                    if sample_seq < last or (
                        sample_seq == last and code == _NORMAL and not sample.status & _FAULT
                    ):
                        kind = "duplicate" if sample_seq == last else "out_of_order"
                        raise self._fault(kind, f"sample seq {sample_seq} after {last}")
                    break
            elif n == CONFIGURE_ACK_SIZE:
                try:
                    ack = unpack_configure_ack(rxv[:n], self.version)
                except ProtocolError as e:
                    raise self._protocol_fault(e) from None
                echo = ack.echo_seq
                if echo == seq:  # the plant answers a COMMAND with an ACK: no session
                    self._configured = False
                    raise self._fault("closed", f"the plant says: {ack.message}")
            else:
                raise self._fault("corrupt", f"a {n}-byte datagram")
            if echo > seq:
                raise self._fault("out_of_order", f"an answer to command {echo} after {seq}")
            # an answer to an older request: discard it, wait for ours until the deadline
            discarded += 1
            self._faults["duplicate" if echo == self._last_echo else "stale"] += 1
            remaining = deadline - perf_counter()
            if remaining <= 0.0:
                raise self._fault("stale", f"only {discarded} answer(s) to older commands in time")
            sock.settimeout(remaining)
            self._timeout_dirty = True
        # ours
        i = self._rtt_i
        self._rtt[i] = perf_counter() - t0
        self._rtt_i = i + 1 if i + 1 < len(self._rtt) else 0
        self._exchanges += 1
        self._last_echo = seq
        self._last_sample_seq = pkt.sample.seq
        self._sample = pkt.sample
        if code == _NORMAL:
            self._applied = pkt.applied
        self._home = pkt.home_offsets
        return pkt

    def _protocol_fault(self, e: ProtocolError) -> LinkFault:
        if e.kind == "version":
            return self._fault("version", str(e))
        return self._fault("corrupt", str(e))


if TYPE_CHECKING:  # UdpRobotIO is a RobotIO
    _check: RobotIO = UdpRobotIO(("127.0.0.1", 1), {})
