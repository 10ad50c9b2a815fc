"""Telemetry round trips on 127.0.0.1 ephemeral ports: subscribe, states, commands."""

import contextlib
import json
import math
import socket
import time

import pytest

from cobot3d.errors import ConfigError
from cobot3d.runtime import (
    TelemetryClient,
    TelemetryCommand,
    TelemetryPublisher,
    parse_udp_address,
)
from cobot3d.types import Mode, WatchdogState

TIMEOUT = 2.0  # generous: only ever waited for when something is wrong


@pytest.fixture
def pub():
    with TelemetryPublisher(("127.0.0.1", 0), rate_hz=64.0) as p:
        yield p


@pytest.fixture
def client(pub):
    with TelemetryClient(pub.address) as c:
        yield c


def subscribed(pub, client):
    client.subscribe()
    assert pub.poll_commands(timeout=TIMEOUT) == []  # a subscription is not a command
    assert client.receive(TIMEOUT) == {"type": "subscribed", "rate_hz": 64.0}
    assert client.address in pub.subscribers


def test_parse_udp_address():
    assert parse_udp_address("udp://127.0.0.1:9870") == ("127.0.0.1", 9870)
    assert parse_udp_address("udp://[::1]:0") == ("::1", 0)
    for bad in ("127.0.0.1:9870", "udp://127.0.0.1", "udp://:80", "udp://h:99999", "udp://h:x"):
        with pytest.raises(ConfigError, match="udp://HOST:PORT"):
            parse_udp_address(bad)


def test_the_publisher_binds_loopback_by_default():
    with TelemetryPublisher() as p:
        host, port = p.address
        assert host == "127.0.0.1" and port > 0


def test_subscribe_and_receive_a_state(pub, client):
    subscribed(pub, client)
    state = {
        "t_s": 1.5,
        "mode": Mode.PATH,
        "watchdog": WatchdogState.ARMED,
        "error_m": 0.0012,
        "position_m": (0.3, -0.1, 0.4),
        "steering_cmd_rad": (0.1, 0.2, 0.3),
        "steering_meas_rad": (0.1, 0.2, math.nan),
        "delta": -1e-4,
        "sigma": 2e-3,
        "loop_rate_hz": 999.8,
        "lateness_p99_s": 7e-6,
    }
    assert pub.publish(state, force=True)
    got = client.receive_state(TIMEOUT)
    assert got is not None
    assert got["type"] == "state" and got["seq"] == 0
    assert got["mode"] == "PATH" and got["watchdog"] == "ARMED"  # enums by name
    assert got["position_m"] == [0.3, -0.1, 0.4]
    assert got["steering_meas_rad"] == [0.1, 0.2, None]  # strict JSON: NaN → null
    assert got["t_s"] == 1.5 and got["lateness_p99_s"] == 7e-6
    pub.publish({"t_s": 1.52}, force=True)
    assert client.receive_state(TIMEOUT)["seq"] == 1


def test_publish_is_decimated_to_the_rate(pub, client):
    subscribed(pub, client)
    # 1 s of calls every 1/1024 s at 64 Hz: every 16th call is sent (exact binary times)
    sent = [pub.publish({"i": i}, t=i / 1024) for i in range(1025)]
    assert sum(sent) == 65
    assert [i for i, s in enumerate(sent) if s][:4] == [0, 16, 32, 48]
    got = [client.receive_state(TIMEOUT) for _ in range(65)]
    assert [g["seq"] for g in got] == list(range(65))
    assert [g["i"] for g in got][:3] == [0, 16, 32]


def test_a_late_publisher_does_not_burst(pub):
    assert pub.publish({}, t=0.0)
    assert pub.publish({}, t=1.0)  # 63 intervals late: one state, then back on rate
    assert not pub.publish({}, t=1.0 + 1 / 128)
    assert pub.publish({}, t=1.0 + 1 / 64)


def test_commands_come_back_from_poll_in_order(pub, client):
    subscribed(pub, client)
    client.command("mode", "path")
    client.command("mode", int(Mode.SAFE))
    client.command("rearm")
    client.command("stop")
    commands = []
    while len(commands) < 4:
        batch = pub.poll_commands(timeout=TIMEOUT)
        assert batch or commands, "no command arrived"
        commands += batch
    me = client.address
    assert commands == [
        TelemetryCommand("mode", Mode.PATH, me),
        TelemetryCommand("mode", Mode.SAFE, me),
        TelemetryCommand("rearm", None, me),
        TelemetryCommand("stop", None, me),
    ]
    acks = [client.receive(TIMEOUT) for _ in range(4)]
    assert [a["cmd"] for a in acks] == ["mode", "mode", "rearm", "stop"]
    assert pub.poll_commands() == []  # non-blocking, nothing left


def test_bad_datagrams_are_answered_with_an_error_and_dropped(pub, client):
    bad = [
        b"\xff\xfe not json",
        json.dumps([1, 2]).encode(),
        json.dumps({"cmd": "explode"}).encode(),
        json.dumps({"cmd": "mode", "mode": "warp"}).encode(),
        json.dumps({"cmd": "mode"}).encode(),
    ]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        raw.bind(("127.0.0.1", 0))
        raw.settimeout(0.05)
        for data in bad:
            raw.sendto(data, pub.address)
        replies, deadline = [], time.monotonic() + TIMEOUT
        while len(replies) < len(bad) and time.monotonic() < deadline:
            assert pub.poll_commands(timeout=0.05) == []  # none is a command
            with contextlib.suppress(TimeoutError):
                replies.append(json.loads(raw.recv(65535)))
    assert len(replies) == len(bad)
    assert all(r["type"] == "error" and r["error"] for r in replies)
    assert "unknown cmd 'explode'" in replies[2]["error"]
    assert "PATH" in replies[3]["error"]


def test_a_bare_subscribe_word_works_and_unsubscribe_stops_the_stream(pub):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        raw.bind(("127.0.0.1", 0))
        raw.settimeout(TIMEOUT)
        raw.sendto(b"subscribe", pub.address)
        pub.poll_commands(timeout=TIMEOUT)
        assert json.loads(raw.recv(65535))["type"] == "subscribed"
        pub.publish({"x": 1}, force=True)
        assert json.loads(raw.recv(65535))["x"] == 1
        raw.sendto(b"unsubscribe", pub.address)
        pub.poll_commands(timeout=TIMEOUT)
        assert json.loads(raw.recv(65535))["type"] == "unsubscribed"
        assert pub.subscribers == ()
        pub.publish({"x": 2}, force=True)
        raw.settimeout(0.05)
        with pytest.raises(TimeoutError):
            raw.recv(65535)


def test_the_oldest_subscriber_is_dropped_beyond_the_limit():
    with TelemetryPublisher(max_subscribers=2) as p:
        clients = [TelemetryClient(p.address).open() for _ in range(3)]
        try:
            for c in clients:
                c.subscribe()
                p.poll_commands(timeout=TIMEOUT)
            assert p.subscribers == tuple(c.address for c in clients[1:])
        finally:
            for c in clients:
                c.close()


def test_client_rejects_malformed_commands(client):
    with pytest.raises(ValueError, match="one of"):
        client.command("reboot")
    with pytest.raises(ValueError, match="mode"):
        client.command("mode")
    with pytest.raises(ValueError, match="mode"):
        client.command("stop", mode="PATH")


def test_closed_endpoints_refuse_to_work_and_close_twice():
    p = TelemetryPublisher()
    with pytest.raises(RuntimeError, match="open"):
        p.publish({}, force=True)
    p.open()
    p.close()
    p.close()
    c = TelemetryClient(("127.0.0.1", 9))
    with pytest.raises(RuntimeError, match="open"):
        c.subscribe()
    c.close()


def test_rate_must_be_positive():
    with pytest.raises(ConfigError, match="rate_hz"):
        TelemetryPublisher(rate_hz=0.0)


# -- push (the browser's drag on a simulated robot) ------------------------------------------
def _replies(raw, pub, n):
    replies, deadline = [], time.monotonic() + TIMEOUT
    commands = []
    while len(replies) < n and time.monotonic() < deadline:
        commands += pub.poll_commands(timeout=0.05)
        with contextlib.suppress(TimeoutError):
            replies.append(json.loads(raw.recv(65535)))
    return replies, commands


def test_a_push_is_refused_unless_the_owner_accepts_pushes(pub, client):
    client.push((0.3, 0.0, 0.4))
    assert pub.poll_commands(timeout=TIMEOUT) == []  # read, answered, not queued
    reply = client.receive(TIMEOUT)
    assert reply["type"] == "error"
    assert reply["error"].startswith("push: this run does not accept pushes")


def test_an_accepted_push_carries_its_target_in_metres_and_null_lets_go():
    with (
        TelemetryPublisher(("127.0.0.1", 0), accept_push=True) as p,
        TelemetryClient(p.address) as c,
    ):
        c.push((0.3, -0.02, 0.4))
        c.push(None)
        commands = []
        while len(commands) < 2:
            batch = p.poll_commands(timeout=TIMEOUT)
            assert batch, "no push arrived"
            commands += batch
        me = c.address
        assert commands[0].kind == "push" and commands[0].sender == me
        assert commands[0].target == pytest.approx((0.3, -0.02, 0.4), abs=1e-15)
        assert commands[1] == TelemetryCommand("push", None, me, None)
        assert [c.receive(TIMEOUT)["cmd"] for _ in range(2)] == ["push", "push"]


def test_malformed_push_targets_are_refused_naming_the_field():
    bad = [
        {"cmd": "push"},
        {"cmd": "push", "target_mm": [1, 2]},
        {"cmd": "push", "target_mm": [1, 2, "3"]},
        {"cmd": "push", "target_mm": [1, 2, True]},
        {"cmd": "push", "target_mm": [1, 2, 1e9]},
        {"cmd": "push", "target_mm": 5},
    ]
    datagrams = [json.dumps(b).encode() for b in bad]
    datagrams.append(b'{"cmd": "push", "target_mm": [NaN, 0, 0]}')  # Python's json reads NaN
    with (
        TelemetryPublisher(("127.0.0.1", 0), accept_push=True) as p,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw,
    ):
        raw.bind(("127.0.0.1", 0))
        raw.settimeout(0.05)
        for data in datagrams:
            raw.sendto(data, p.address)
        replies, commands = _replies(raw, p, len(datagrams))
    assert commands == []
    assert len(replies) == len(datagrams)
    for r in replies:
        assert r["type"] == "error" and "push target_mm" in r["error"], r
        assert "[x, y, z] in mm" in r["error"]


def test_the_client_sends_pushes_only_through_push():
    with TelemetryClient(("127.0.0.1", 9)) as c:
        with pytest.raises(ValueError, match="push: push"):
            c.command("push")
        with pytest.raises(ValueError, match="three finite numbers"):
            c.push((0.0, math.nan, 0.0))
