"""The robot link end to end: UdpRobotIO ⇄ (fault-injecting proxy) ⇄ PlantServer ⇄ FakeIO.

Every socket has a timeout and is closed; every wait is bounded.
"""

from __future__ import annotations

import heapq
import itertools
import json
import math
import random
import selectors
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from cobot3d.errors import ConfigError
from cobot3d.hw import protocol as p
from cobot3d.hw.base import SampleStatus
from cobot3d.hw.server import PlantServer
from cobot3d.hw.udp import UdpRobotIO, parse_udp_address
from cobot3d.types import RawSample, SafeState, SteeringCommand
from udp_fake import HOME_OFFSETS, FakeFactory

TESTS = Path(__file__).resolve().parent
SAFE = int(SampleStatus.SAFE_STATE)


def cmd(i: int) -> SteeringCommand:
    """A command whose first wheel exceeds the fake's ±1 rad limit now and then."""
    return SteeringCommand((0.002 * i - 1.5, 0.5, -0.25), (0.1, 0.0, -0.1))


def clipped(c: SteeringCommand) -> SteeringCommand:
    s = tuple(min(1.0, max(-1.0, a)) for a in c.steering)
    return SteeringCommand((s[0], s[1], s[2]), c.rates)


def wait_for(condition: Callable[[], bool], timeout: float = 1.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.002)
    return condition()


def assert_finite(*values: object) -> None:
    for v in values:
        if isinstance(v, tuple):
            assert_finite(*v)
        elif isinstance(v, float):
            assert math.isfinite(v)


@contextmanager
def plant(
    factory: FakeFactory | None = None, command_timeout_s: float = 0.5, port: int = 0
) -> Iterator[tuple[PlantServer, tuple[str, int], FakeFactory]]:
    factory = factory or FakeFactory()
    server = PlantServer(("127.0.0.1", port), make_io=factory, command_timeout_s=command_timeout_s)
    address = server.open()
    stop = threading.Event()
    thread = threading.Thread(target=server.serve_forever, args=(stop,), daemon=True)
    thread.start()
    try:
        yield server, address, factory
    finally:
        stop.set()
        thread.join(2.0)
        assert not thread.is_alive()
        server.close()


@contextmanager
def client(address: tuple[str, int], config: dict | None = None, **kw) -> Iterator[UdpRobotIO]:
    kw.setdefault("timeout_s", 0.25)  # generous: the nominal tests do not test timing
    # so generous no CONFIGURE is retransmitted on a loaded machine: a retransmission is
    # answered twice (the plant repeats its ACK), and the client rightly counts the second
    # ACK as a stale datagram, which the nominal tests' "no fault" checks would see
    kw.setdefault("configure_timeout_s", 5.0)
    io = UdpRobotIO(address, config if config is not None else {"limit": 1.0}, **kw)
    try:
        yield io
    finally:
        io.close()


Policy = Callable[[int, bytes], list[tuple[float, bytes]]]


class Proxy:
    """A UDP relay between one client and a server that can drop, delay, duplicate,
    reorder and corrupt packets: ``to_server(i, data)`` / ``to_client(i, data)`` return the
    (delay s, bytes) to forward for the i-th packet of that direction."""

    def __init__(self, server: tuple[str, int]) -> None:
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.back.connect(server)
        for s in (self.front, self.back):
            s.setblocking(False)
        self.address = self.front.getsockname()
        self.to_server: Policy = lambda i, d: [(0.0, d)]
        self.to_client: Policy = lambda i, d: [(0.0, d)]
        self.n_up = self.n_down = 0
        self._client: tuple[str, int] | None = None
        self._queue: list[tuple[float, int, bool, bytes]] = []
        self._tie = itertools.count()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        with selectors.DefaultSelector() as sel:
            sel.register(self.front, selectors.EVENT_READ)
            sel.register(self.back, selectors.EVENT_READ)
            while not self._stop.is_set():
                now = time.monotonic()
                while self._queue and self._queue[0][0] <= now:
                    _, _, up, data = heapq.heappop(self._queue)
                    try:
                        if up:
                            self.back.send(data)
                        elif self._client is not None:
                            self.front.sendto(data, self._client)
                    except OSError:
                        pass
                wait = 0.005 if not self._queue else max(0.0, self._queue[0][0] - now)
                for key, _ in sel.select(min(wait, 0.005)):
                    try:
                        if key.fileobj is self.front:
                            data, self._client = self.front.recvfrom(65536)
                            outs, up = self.to_server(self.n_up, data), True
                            self.n_up += 1
                        else:
                            data = self.back.recv(65536)
                            outs, up = self.to_client(self.n_down, data), False
                            self.n_down += 1
                    except OSError:
                        continue
                    for delay, out in outs:
                        heapq.heappush(
                            self._queue, (time.monotonic() + delay, next(self._tie), up, out)
                        )

    def tamper(self, direction: str, action: Callable[[bytes], list[tuple[float, bytes]]]) -> None:
        """Apply ``action`` to the next datagram ``direction`` ("to_server"/"to_client")
        counted from now — not from the session's start: on a loaded machine the client
        may have resent a CONFIGURE, and the extra answer would shift a fixed index."""
        base = self.n_up if direction == "to_server" else self.n_down
        setattr(self, direction, only(base, action))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.front.close()
        self.back.close()


@contextmanager
def proxied(
    command_timeout_s: float = 0.5,
) -> Iterator[tuple[Proxy, PlantServer, FakeFactory]]:
    with plant(command_timeout_s=command_timeout_s) as (server, address, factory):
        proxy = Proxy(address)
        try:
            yield proxy, server, factory
        finally:
            proxy.close()


def only(index: int, action: Callable[[bytes], list[tuple[float, bytes]]]) -> Policy:
    """Apply ``action`` to the packet number ``index``; pass the others."""
    return lambda i, d: action(d) if i == index else [(0.0, d)]


def flip(offset: int) -> Callable[[bytes], list[tuple[float, bytes]]]:
    def action(d: bytes) -> list[tuple[float, bytes]]:
        b = bytearray(d)
        b[offset] ^= 0x40
        return [(0.0, bytes(b))]

    return action


def forge(edit: Callable[[p.SamplePacket], p.SamplePacket]) -> Callable[[bytes], list]:
    """Rewrite a SAMPLE (with a valid CRC): a misbehaving plant, not line noise."""

    def action(d: bytes) -> list[tuple[float, bytes]]:
        s = edit(p.unpack_sample(d))
        data = bytearray(p.pack_sample(*s[:5], s.sample, s.applied, s.home_offsets))
        return [(0.0, bytes(data))]

    return action


# ---- the nominal exchange ------------------------------------------------------------


def test_constructors_touch_nothing():
    server = PlantServer(("127.0.0.1", 1), make_io=FakeFactory())
    assert server.address is None and not server.in_session
    io = UdpRobotIO(("192.0.2.1", 9), {"a": [1, 2]})  # TEST-NET-1: unreachable
    assert io.stats().exchanges == 0
    io.close()  # nothing was opened: a no-op
    with pytest.raises(ConfigError, match="JSON"):
        UdpRobotIO(("127.0.0.1", 9), {"a": object()})
    with pytest.raises(ConfigError, match="JSON"):
        UdpRobotIO(("127.0.0.1", 9), {"a": math.nan})
    with pytest.raises(ConfigError, match="at most"):
        UdpRobotIO(("127.0.0.1", 9), {"a": "x" * p.MAX_CONFIG_BYTES})
    with pytest.raises(ConfigError, match="timeout_s"):
        UdpRobotIO(("127.0.0.1", 9), {}, timeout_s=0)
    with pytest.raises(ValueError, match="command_timeout_s"):
        PlantServer(("127.0.0.1", 0), make_io=FakeFactory(), command_timeout_s=-1)


def test_parse_udp_address():
    assert parse_udp_address("udp://127.0.0.1:9000") == ("127.0.0.1", 9000)
    assert parse_udp_address("localhost:1") == ("localhost", 1)
    for bad in ("udp://127.0.0.1", "tcp://h:1/x", "h:0", "h:70000", ":5", "h:x"):
        with pytest.raises(ConfigError, match="udp://HOST:PORT"):
            parse_udp_address(bad)


def test_a_thousand_periods():
    with plant() as (server, address, factory), client(address) as io:
        io.configure()
        io.configure()  # idempotent
        io.activate()
        first = io.read()  # POLL: nothing applied, nothing advanced
        assert first == RawSample(0.0, 0, (0, 0, 0), (0, 0, 0), (0.0, 0.0, -1.0), 2)
        fake = factory.created[0]
        assert fake.calls == ["configure", "activate"] and fake.config == {"limit": 1.0}
        for i in range(1, 1001):
            command = cmd(i)
            applied = io.write(command)
            assert applied == clipped(command)
            sample = io.read()
            assert sample.seq == i and sample.t == pytest.approx(1e-3 * i)
            assert sample.joint_counts == (i, -i, 2 * i)
            assert sample.steering_counts == tuple(round(1000 * a) for a in applied.steering)
            assert sample.force_L2 == (0.5 * i, 0.0, -1.0)
            assert sample.status == SampleStatus.NOT_HOMED
            assert io.read() is sample  # read() does not exchange
        assert fake.count == 1000 and fake.written == [cmd(i) for i in range(1, 1001)]
        stats = io.stats()
        assert stats.exchanges == 1001 and stats.rtt_count == 1001
        assert 0 < stats.rtt_median_s <= stats.rtt_p99_s <= stats.rtt_max_s < io.timeout_s
        assert set(stats.faults.values()) == {0}
        assert server.stats.commands == 1001 and server.stats.dropped_total() == 0
        io.close()
        assert wait_for(lambda: fake.closed)
        assert fake.calls[-2:] == ["deactivate", "close"]
        assert not server.in_session


def test_lifecycle_commands():
    with plant() as (_server, address, factory), client(address) as io:
        io.configure()
        io.activate()
        fake = factory.created[0]
        assert io.home() == HOME_OFFSETS
        assert io.read().status == 0  # homed now
        io.write(cmd(0))
        io.safe_state(SafeState.LOCK)
        assert fake.safe_calls == [SafeState.LOCK]
        assert io.read().status & SAFE
        held = io.write(SteeringCommand((0.9, 0.9, 0.9), (0.0, 0.0, 0.0)))
        assert held == clipped(cmd(0))  # ignored in the safe state
        assert io.read().status & SAFE
        io.rearm()
        assert not io.read().status & SAFE
        assert io.write(cmd(500)) == clipped(cmd(500))
        io.safe_state(SafeState.HOLD)
        assert fake.safe_calls == [SafeState.LOCK, SafeState.HOLD]
        with pytest.raises(ValueError, match="LOCK or HOLD"):
            io.safe_state(SafeState.NONE)
        io.rearm()
        io.deactivate()
        io.activate()
        assert fake.calls[-3:] == ["rearm", "deactivate", "activate"]
        assert io.read().seq == 3  # three NORMAL writes so far (one held)
        assert set(io.faults.values()) == {0}


def test_rtt_ring_keeps_the_last_n():
    with plant() as (_server, address, _f), client(address, rtt_history=8) as io:
        io.configure()
        for i in range(20):
            io.write(cmd(i))
        rtts = io.round_trip_times()
        assert len(rtts) == 8 and all(0 < r < io.timeout_s for r in rtts)
        assert io.stats().exchanges == 20 and io.stats().rtt_count == 8


# ---- configuration -------------------------------------------------------------------


def test_config_error_comes_back_as_config_error():
    with plant() as (server, address, _factory):
        with client(address, {"error": "robot.L1 = -1: must be > 0"}) as io:
            with pytest.raises(ConfigError, match=r"robot\.L1 = -1: must be > 0"):
                io.configure()
            with pytest.raises(p.LinkFault) as e:  # not configured
                io.write(cmd(0))
            assert e.value.kind == "closed"
        with (
            client(address, {"crash": "no such device"}) as io,
            pytest.raises(ConfigError, match="RuntimeError: no such device"),
        ):
            io.configure()
        with client(address) as io:  # the plant serves on
            io.configure()
            assert io.write(cmd(1)) == clipped(cmd(1))
        assert server.stats.configure_errors == 2 and server.stats.sessions == 1


def test_version_mismatch():
    with plant() as (_server, address, _factory):
        with client(address, version=2) as io:
            with pytest.raises(p.LinkFault, match="version") as e:
                io.configure()
            assert e.value.kind == "version"
        with client(address, config_version=7) as io:
            with pytest.raises(p.LinkFault, match="configuration version 7") as e:
                io.configure()
            assert e.value.kind == "version"


def test_no_plant_is_a_timeout():
    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    silent.bind(("127.0.0.1", 0))  # bound, never answers
    closed = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    closed.bind(("127.0.0.1", 0))
    closed_address = closed.getsockname()
    closed.close()  # nobody listens: ICMP port unreachable
    try:
        for address in (silent.getsockname(), closed_address):
            with client(address, configure_timeout_s=0.05, configure_tries=2) as io:
                t0 = time.monotonic()
                with pytest.raises(p.LinkFault) as e:
                    io.configure()
                assert e.value.kind == "timeout"
                assert time.monotonic() - t0 < 1.0
    finally:
        silent.close()


def test_retransmitted_configure_configures_once():
    with proxied() as (proxy, server, factory):
        proxy.tamper("to_client", lambda d: [])  # the first ACK is lost
        with client(proxy.address, configure_timeout_s=0.1) as io:
            io.configure()
            assert io.write(cmd(3)) == clipped(cmd(3))
        assert len(factory.created) == 1 and server.stats.sessions == 1
        # at least the one retransmission (a loaded machine may need more 0.1-s tries)
        assert server.stats.dropped["configure_repeat"] >= 1


def test_plant_restart_is_closed_then_reconfigure():
    with plant() as (_server, address, _factory):
        io = UdpRobotIO(address, {"limit": 1.0})
        try:
            io.configure()
            io.write(cmd(1))
        except BaseException:
            io.close()
            raise
    try:
        # the plant is gone: the write is refused (ICMP) or times out
        with pytest.raises(p.LinkFault) as e:
            io.write(cmd(2))
        assert e.value.kind in ("closed", "timeout")
        with plant(port=address[1]) as (_server, _address, factory):
            # a restarted plant has no session: it answers NO_SESSION
            with pytest.raises(p.LinkFault, match="no session") as e:
                io.write(cmd(3))
            assert e.value.kind == "closed"
            io.configure()  # configure again: a new session
            assert io.write(cmd(4)) == clipped(cmd(4))
            assert factory.created[0].count == 1
    finally:
        io.close()


# ---- the plant's watchdog ------------------------------------------------------------


def test_plant_locks_itself_when_commands_stop():
    with plant(command_timeout_s=0.1) as (server, address, factory), client(address) as io:
        io.configure()
        fake = factory.created[0]
        for i in range(100):  # commands in time: no trip
            io.write(cmd(i))
        assert fake.safe_calls == [] and server.stats.safe_trips == 0
        t0 = time.monotonic()
        assert wait_for(lambda: fake.safe_calls == [SafeState.LOCK], 1.0)
        assert time.monotonic() - t0 >= 0.06
        assert server.stats.safe_trips == 1
        held = io.write(SteeringCommand((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
        assert held == clipped(cmd(99))
        assert io.read().status & SAFE
        time.sleep(0.25)  # already in LOCK: no second safe_state call
        assert fake.safe_calls == [SafeState.LOCK]
        io.write(cmd(0))
        assert io.read().status & SAFE  # until REARM
        io.rearm()
        assert not io.read().status & SAFE
        assert io.write(cmd(7)) == clipped(cmd(7))


@pytest.mark.parametrize("kind", [SafeState.LOCK, SafeState.HOLD])
def test_plant_enters_its_safe_state_without_a_first_command(kind):
    factory = FakeFactory()
    server = PlantServer(("127.0.0.1", 0), make_io=factory, command_timeout_s=0.05, safe_kind=kind)
    address = server.open()
    thread = threading.Thread(
        target=server.serve, kwargs={"max_seconds": 2.0, "max_sessions": 1}, daemon=True
    )
    thread.start()
    try:
        with client(address) as io:
            io.configure()
            assert wait_for(lambda: factory.created[0].safe_calls == [kind], 1.0)
            assert io.read().status & SAFE
    finally:
        thread.join(3.0)
        server.close()
    assert not thread.is_alive() and server.address is None  # serve() closed it


def test_a_failing_robot_is_reported_as_fault():
    with plant() as (server, address, factory), client(address, {"explode_at": 3}) as io:
        io.configure()
        fake = factory.created[0]
        io.write(cmd(1))
        io.write(cmd(2))
        held = io.write(cmd(3))  # the robot raises: the plant answers FAULT, and locks
        assert held == clipped(cmd(2))
        sample = io.read()
        assert sample.status & SampleStatus.FAULT and sample.status & SAFE
        assert sample.seq == 3  # a fresh sample: the robot still reads
        assert fake.safe_calls == [SafeState.LOCK] and server.stats.io_errors == 1
        io.rearm()
        assert io.read().status & (SampleStatus.FAULT | SAFE) == 0
        assert io.write(cmd(4)) == clipped(cmd(4))


def test_foreign_commands_are_dropped():
    with plant() as (server, address, factory), client(address) as io:
        io.configure()
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
            other.settimeout(0.05)
            other.sendto(p.pack_command(10**6, 0.0, 0, (1.0,) * 3, (0.0,) * 3), address)
            with pytest.raises(TimeoutError):
                other.recv(2048)
        assert io.write(cmd(1)) == clipped(cmd(1))
        assert factory.created[0].count == 1
        assert server.stats.dropped["foreign"] == 1


# ---- fault injection -----------------------------------------------------------------

DROP: Callable[[bytes], list] = lambda d: []  # noqa: E731


@pytest.mark.parametrize("direction", ["to_server", "to_client"])
def test_a_lost_packet_is_a_timeout_then_the_link_recovers(direction):
    with proxied() as (proxy, _server, _factory), client(proxy.address, timeout_s=0.05) as io:
        io.configure()
        io.write(cmd(1))
        proxy.tamper(direction, DROP)  # the second COMMAND / SAMPLE
        with pytest.raises(p.LinkFault) as e:
            io.write(cmd(2))
        assert e.value.kind == "timeout"
        for i in range(3, 10):
            assert io.write(cmd(i)) == clipped(cmd(i))
        assert io.faults["timeout"] == 1 and io.faults["stale"] == 0


def test_a_late_sample_is_discarded_as_stale():
    with proxied() as (proxy, _server, _factory), client(proxy.address, timeout_s=0.1) as io:
        io.configure()
        io.write(cmd(1))
        proxy.tamper("to_client", lambda d: [(0.15, d)])
        with pytest.raises(p.LinkFault) as e:
            io.write(cmd(2))
        assert e.value.kind == "timeout"
        time.sleep(0.1)  # the late sample is in the socket now
        assert io.write(cmd(3)) == clipped(cmd(3))
        assert io.read().seq == 3
        assert io.faults["stale"] == 1


def test_only_stale_samples_is_a_stale_fault():
    with proxied() as (proxy, _server, _factory), client(proxy.address, timeout_s=0.1) as io:
        io.configure()
        io.write(cmd(1))
        proxy.to_client = lambda i, d: [(0.15, d)]  # every sample later than the deadline
        with pytest.raises(p.LinkFault) as e:
            io.write(cmd(2))  # t = 0: its sample comes at 0.15
        assert e.value.kind == "timeout"
        with pytest.raises(p.LinkFault) as e:
            io.write(cmd(3))  # t = 0.1, deadline 0.2: only sample 2 (stale) at 0.15
        assert e.value.kind == "stale"


def test_duplicates_are_discarded_both_ways():
    with proxied() as (proxy, server, factory), client(proxy.address) as io:
        io.configure()
        proxy.to_server = lambda i, d: [(0.0, d), (0.0, d)]
        proxy.to_client = lambda i, d: [(0.0, d), (0.0, d)]
        for i in range(1, 51):
            assert io.write(cmd(i)) == clipped(cmd(i))
            assert io.read().seq == i
        assert factory.created[0].count == 50
        assert io.faults["duplicate"] >= 49  # the copy of each sample, read in the next write
        assert wait_for(lambda: server.stats.dropped.get("duplicate", 0) >= 50)


def swap(index: int) -> Policy:
    """Hold packet ``index`` and send it right after packet ``index + 1``."""
    held: list[bytes] = []

    def policy(i: int, d: bytes) -> list[tuple[float, bytes]]:
        if i == index:
            held.append(d)
            return []
        if i == index + 1:
            return [(0.0, d), *[(0.0, h) for h in held]]
        return [(0.0, d)]

    return policy


def test_reordered_commands_are_dropped_by_the_plant():
    with proxied() as (proxy, server, factory), client(proxy.address, timeout_s=0.05) as io:
        io.configure()
        io.write(cmd(1))
        proxy.to_server = swap(2)  # COMMAND 2 arrives after COMMAND 3
        with pytest.raises(p.LinkFault) as e:
            io.write(cmd(2))
        assert e.value.kind == "timeout"
        assert io.write(cmd(3)) == clipped(cmd(3))
        assert wait_for(lambda: server.stats.dropped.get("out_of_order", 0) == 1)
        assert factory.created[0].written == [cmd(1), cmd(3)]
        assert io.write(cmd(4)) == clipped(cmd(4))


def test_reordered_samples_are_discarded_as_stale():
    with proxied() as (proxy, _server, _factory), client(proxy.address, timeout_s=0.05) as io:
        io.configure()
        io.write(cmd(1))
        proxy.to_client = swap(2)  # SAMPLE 2 arrives after SAMPLE 3
        with pytest.raises(p.LinkFault) as e:
            io.write(cmd(2))
        assert e.value.kind == "timeout"
        assert io.write(cmd(3)) == clipped(cmd(3))
        assert io.write(cmd(4)) == clipped(cmd(4))  # discards the old SAMPLE 2 first
        assert io.faults["stale"] == 1
        assert io.read().seq == 4


@pytest.mark.parametrize("offset", [0, 5, 9, 23, 40, 100, 163])
def test_a_corrupted_sample_is_a_corrupt_fault(offset):
    with proxied() as (proxy, _server, _factory), client(proxy.address) as io:
        io.configure()
        io.write(cmd(1))
        proxy.tamper("to_client", flip(offset))
        with pytest.raises(p.LinkFault) as e:
            io.write(cmd(2))
        assert e.value.kind == "corrupt"
        assert io.write(cmd(3)) == clipped(cmd(3))


def test_a_corrupted_command_is_dropped_by_the_plant():
    with proxied() as (proxy, server, factory), client(proxy.address, timeout_s=0.05) as io:
        io.configure()
        proxy.tamper("to_server", flip(30))  # the first COMMAND's steering
        with pytest.raises(p.LinkFault) as e:
            io.write(cmd(1))
        assert e.value.kind == "timeout"
        assert server.stats.dropped["crc"] == 1 and factory.created[0].count == 0
        assert io.write(cmd(2)) == clipped(cmd(2))


def test_truncated_and_foreign_datagrams_are_corrupt():
    with proxied() as (proxy, _server, _factory), client(proxy.address) as io:
        io.configure()
        proxy.tamper("to_client", lambda d: [(0.0, d[:100])])
        with pytest.raises(p.LinkFault) as e:
            io.write(cmd(1))
        assert e.value.kind == "corrupt"
        proxy.tamper("to_client", lambda d: [(0.0, b"C3D0" + d[4:])])
        with pytest.raises(p.LinkFault) as e:
            io.write(cmd(2))
        assert e.value.kind == "corrupt"


def test_a_non_finite_sample_is_never_returned():
    with proxied() as (proxy, _server, _factory), client(proxy.address) as io:
        io.configure()
        io.write(cmd(1))
        nan_force = forge(lambda s: s._replace(sample=s.sample._replace(force_L2=(math.nan,) * 3)))
        proxy.tamper("to_client", nan_force)
        with pytest.raises(p.LinkFault) as e:
            io.write(cmd(2))
        assert e.value.kind == "corrupt"
        inf_applied = forge(lambda s: s._replace(applied=s.applied._replace(rates=(math.inf,) * 3)))
        proxy.tamper("to_client", inf_applied)
        with pytest.raises(p.LinkFault) as e:
            io.write(cmd(3))
        assert e.value.kind == "corrupt"
        assert_finite(io.read(), io.write(cmd(4)))


@pytest.mark.parametrize(
    ("sample_seq", "kind"), [(lambda s: s - 1, "duplicate"), (lambda s: s - 2, "out_of_order")]
)
def test_a_sample_seq_that_does_not_increase(sample_seq, kind):
    with proxied() as (proxy, _server, _factory), client(proxy.address) as io:
        io.configure()
        io.write(cmd(1))
        io.write(cmd(2))
        replay = forge(lambda s: s._replace(sample=s.sample._replace(seq=sample_seq(s.sample.seq))))
        proxy.tamper("to_client", replay)
        with pytest.raises(p.LinkFault) as e:
            io.write(cmd(3))
        assert e.value.kind == kind


def test_an_answer_from_the_future_is_out_of_order():
    with proxied() as (proxy, _server, _factory), client(proxy.address) as io:
        io.configure()
        proxy.tamper("to_client", forge(lambda s: s._replace(echo_seq=s.echo_seq + 5)))
        with pytest.raises(p.LinkFault) as e:
            io.write(cmd(1))
        assert e.value.kind == "out_of_order"


def test_random_faults_never_return_garbage():
    rng = random.Random(0)

    def chaos(i: int, d: bytes) -> list[tuple[float, bytes]]:
        r = rng.random()
        if r < 0.04:
            return []
        if r < 0.08:
            return [(0.0, d), (0.0, d)]
        if r < 0.12:
            return [(0.015, d)]
        if r < 0.16:
            b = bytearray(d)
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
            return [(0.0, bytes(b))]
        return [(0.0, d)]

    with proxied() as (proxy, _server, factory), client(proxy.address, timeout_s=0.01) as io:
        io.configure()
        proxy.to_server = chaos
        proxy.to_client = chaos
        kinds: dict[str, int] = {}
        ok = 0
        for i in range(300):
            try:
                applied = io.write(cmd(i))
            except p.LinkFault as e:
                kinds[e.kind] = kinds.get(e.kind, 0) + 1
                continue
            ok += 1
            assert applied == clipped(cmd(i))
            sample = io.read()
            assert_finite(applied, sample)
            assert sample.seq == factory.created[0].written.index(cmd(i)) + 1
        assert ok > 150
        assert set(kinds) <= {"timeout", "stale", "corrupt"}
        assert kinds.get("timeout", 0) > 0 and kinds.get("corrupt", 0) > 0


# ---- a real second process -----------------------------------------------------------


def test_plant_in_a_second_process():
    code = f"import sys; sys.path.insert(0, {str(TESTS)!r}); import udp_fake; udp_fake.main()"
    proc = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout is not None
        port = int(proc.stdout.readline())
        with client(("127.0.0.1", port), {"limit": 0.5}, timeout_s=0.5) as io:
            io.configure()
            io.activate()
            assert io.read().seq == 0
            for i in range(200):
                applied = io.write(cmd(i))
                s = tuple(min(0.5, max(-0.5, a)) for a in cmd(i).steering)
                assert applied.steering == s
            assert io.read().seq == 200
            assert io.home() == HOME_OFFSETS
        out, err = proc.communicate(timeout=5)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    stats = json.loads(out.strip().splitlines()[-1])
    assert stats == {"sessions": 1, "commands": 203, "dropped": {}}


def test_a_non_finite_command_is_never_put_on_the_wire():
    import math as _m

    from cobot3d.hw.udp import UdpRobotIO
    from cobot3d.types import SteeringCommand

    io = UdpRobotIO(("127.0.0.1", 9), {"scenario": {}})  # nothing is sent: no socket opened
    with pytest.raises(ValueError, match="refusing to send a non-finite steering command"):
        io.write(SteeringCommand((_m.nan, 0.0, 0.0), (0.0, 0.0, 0.0)))
    with pytest.raises(ValueError, match="non-finite"):
        io.write(SteeringCommand((0.0, 0.0, 0.0), (0.0, _m.inf, 0.0)))
