"""The robot link's packet format (cobot3d.hw.protocol, docs/protocol.md)."""

from __future__ import annotations

import inspect
import math
import struct
import zlib
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from cobot3d.errors import Cobot3dError
from cobot3d.hw import protocol as p
from cobot3d.types import RawSample, SteeringCommand

DOCS = Path(__file__).resolve().parents[1] / "docs" / "protocol.md"

SAMPLE = RawSample(0.125, 7, (1, -2, 3), (400, -500, 600), (0.5, -1.5, 2.25), 3)
APPLIED = SteeringCommand((0.1, -0.2, 0.3), (1.0, -2.0, 3.0))


def every_packet() -> dict[str, bytes]:
    return {
        "configure": p.pack_configure(1, 0.5, '{"robot": "prototype", "é": 1}'),
        "configure_ack": p.pack_configure_ack(2, 0.25, 1, 0.5, p.AckCode.CONFIG_ERROR, "bad"),
        "command": p.pack_command(3, 1.5, p.CommandCode.NORMAL, APPLIED.steering, APPLIED.rates),
        "sample": p.pack_sample(4, 2.5, 3, 1.5, 0, SAMPLE, APPLIED, (11, -22, 33)),
    }


def recrc(data: bytes | bytearray) -> bytes:
    """The same bytes with a valid CRC (to reach the checks after the CRC)."""
    body = bytes(data[:-4])
    return body + struct.pack("<I", zlib.crc32(body))


def test_sizes_are_the_documented_ones():
    assert (p.HEADER_SIZE, p.COMMAND_SIZE, p.SAMPLE_SIZE) == (20, 76, 164)
    assert (p.CONFIGURE_OVERHEAD, p.CONFIGURE_ACK_SIZE) == (32, 1068)
    packets = every_packet()
    assert len(packets["command"]) == p.COMMAND_SIZE
    assert len(packets["sample"]) == p.SAMPLE_SIZE
    assert len(packets["configure_ack"]) == p.CONFIGURE_ACK_SIZE
    assert len(packets["configure"]) == p.CONFIGURE_OVERHEAD + len(
        '{"robot": "prototype", "é": 1}'.encode()
    )
    text = DOCS.read_text()
    for size in (20, 32, 76, 164, 1068):
        assert f"{size} bytes" in text


def _crc32_bitwise(data: bytes) -> int:
    """CRC-32/ISO-HDLC bit by bit (reflected polynomial 0xEDB88320, init and final XOR
    0xFFFFFFFF): an implementer's reference, independent of zlib."""
    crc = 0xFFFFFFFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ (0xEDB88320 if crc & 1 else 0)
    return crc ^ 0xFFFFFFFF


def test_crc_is_the_standard_crc32():
    """Every packet ends with the CRC-32/ISO-HDLC of the bytes before it, little-endian —
    checked with a bitwise reference whose check value is the one docs/protocol.md quotes."""
    assert _crc32_bitwise(b"123456789") == 0xCBF43926
    assert "0xCBF43926" in DOCS.read_text()
    for name, data in every_packet().items():
        (crc,) = struct.unpack("<I", data[-4:])
        assert crc == _crc32_bitwise(data[:-4]), name


def test_docs_example_packets_match_the_code():
    """The hex dumps in docs/protocol.md are what this implementation produces."""
    text = DOCS.read_text().replace(" ", "").replace("\n", "")
    command = p.pack_command(1, 0.5, p.CommandCode.NORMAL, (0.25, -0.5, 1.0), (0.0, 0.0, 0.0))
    assert command.hex() in text
    sample = p.pack_sample(
        1,
        0.25,
        1,
        0.5,
        0,
        RawSample(0.001, 1, (100, -200, 300), (250, -500, 1000), (1.0, 0.0, -2.0), 0),
        SteeringCommand((0.25, -0.5, 1.0), (0.0, 0.0, 0.0)),
        (0, 0, 0),
    )
    assert sample.hex() in text


def test_header_fields_at_their_offsets():
    data = p.pack_command(0x01020304, 2.0, p.CommandCode.HOME, (0.0,) * 3, (0.0,) * 3)
    assert data[0:4] == b"C3D1"
    assert data[4:6] == p.PROTOCOL_VERSION.to_bytes(2, "little")
    assert data[6] == p.PacketType.COMMAND
    assert data[7] == 0  # flags
    assert data[8:12] == bytes([4, 3, 2, 1])  # little-endian
    assert struct.unpack_from("<d", data, 12) == (2.0,)
    assert struct.unpack_from("<I", data, 20) == (p.CommandCode.HOME,)
    assert struct.unpack_from("<I", data, 72) == (zlib.crc32(data[:72]),)


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
vec3 = st.tuples(finite, finite, finite)
int3 = st.tuples(*[st.integers(-(2**31), 2**31 - 1)] * 3)
u32 = st.integers(0, 2**32 - 1)


@given(u32, finite, st.sampled_from(list(p.CommandCode)), vec3, vec3)
def test_command_round_trip(seq, t, code, steering, rates):
    out = p.unpack_command(p.pack_command(seq, t, code, steering, rates))
    assert out == p.CommandPacket(seq, t, code, SteeringCommand(steering, rates))
    assert p.unpack(p.pack_command(seq, t, code, steering, rates)) == out


def test_command_passes_non_finite_values_on():
    """The plant's RobotIO refuses them (it holds its last command), not the protocol."""
    out = p.unpack_command(p.pack_command(1, 0.0, 0, (math.nan, 0.0, 0.0), (0.0, math.inf, 0)))
    assert math.isnan(out.command.steering[0])
    assert out.command.rates[1] == math.inf


@given(u32, finite, u32, finite, st.sampled_from(list(p.CommandCode)), finite, u32, u32)
def test_sample_round_trip_scalars(seq, t_send, echo_seq, echo_t, code, t, sample_seq, status):
    sample = RawSample(t, sample_seq, (1, 2, 3), (4, 5, 6), (0.0, 1.0, -1.0), status)
    out = p.unpack_sample(p.pack_sample(seq, t_send, echo_seq, echo_t, code, sample, APPLIED))
    assert out == p.SamplePacket(seq, t_send, echo_seq, echo_t, code, sample, APPLIED, (0, 0, 0))


@given(int3, int3, int3, vec3, vec3, vec3)
def test_sample_round_trip_vectors(joints, counts, offsets, force, steering, rates):
    sample = RawSample(1.0, 9, joints, counts, force, 0)
    applied = SteeringCommand(steering, rates)
    data = p.pack_sample(1, 2.0, 3, 4.0, 0, sample, applied, offsets)
    out = p.unpack(data)
    assert out == p.SamplePacket(1, 2.0, 3, 4.0, 0, sample, applied, offsets)


@given(st.text(max_size=300), st.integers(0, 65535))
def test_configure_round_trip(text, config_version):
    data = p.pack_configure(5, 1.25, text, config_version)
    assert p.unpack_configure(data) == p.ConfigurePacket(5, 1.25, config_version, text)
    assert p.unpack(data) == p.ConfigurePacket(5, 1.25, config_version, text)


def test_configure_of_the_largest_size():
    text = "x" * p.MAX_CONFIG_BYTES
    data = p.pack_configure(1, 0.0, text)
    assert len(data) == p.MAX_PACKET_SIZE
    assert p.unpack_configure(data).config_json == text
    with pytest.raises(p.ProtocolError) as e:
        p.pack_configure(1, 0.0, text + "x")
    assert e.value.kind == "size"


@given(st.sampled_from(list(p.AckCode)), st.text(max_size=1200))
def test_configure_ack_round_trip(code, message):
    out = p.unpack_configure_ack(p.pack_configure_ack(1, 2.0, 3, 4.0, code, message, 2))
    raw = message.encode()
    if len(raw) <= p.MAX_MESSAGE_BYTES:
        assert out == p.ConfigureAckPacket(1, 2.0, 3, 4.0, code, 2, message)
    else:  # cut on a character boundary
        assert message.startswith(out.message)
        assert p.MAX_MESSAGE_BYTES - 4 < len(out.message.encode()) <= p.MAX_MESSAGE_BYTES


@pytest.mark.parametrize("name", sorted(every_packet()))
def test_any_corrupted_byte_is_a_crc_error(name):
    data = every_packet()[name]
    for i in range(len(data)):
        for flip in (0x01, 0x80, 0xFF):
            bad = bytearray(data)
            bad[i] ^= flip
            with pytest.raises(p.ProtocolError) as e:
                p.unpack(bad)
            assert e.value.kind == "crc", (name, i, flip)


@pytest.mark.parametrize("name", sorted(every_packet()))
def test_checks_after_the_crc(name):
    data = bytearray(every_packet()[name])
    cases = {
        "magic": (0, b"C3D2"),
        "version": (4, (p.PROTOCOL_VERSION + 1).to_bytes(2, "little")),
        "type": (6, b"\x09"),
    }
    for kind, (offset, patch) in cases.items():
        bad = bytearray(data)
        bad[offset : offset + len(patch)] = patch
        with pytest.raises(p.ProtocolError) as e:
            p.unpack(recrc(bad))
        assert e.value.kind == kind
    # one byte longer or shorter, with a valid CRC
    for bad in (recrc(data[:-5] + data[-4:]), recrc(data[:-4] + b"\x00" + data[-4:])):
        with pytest.raises(p.ProtocolError) as e:
            p.unpack(bad)
        assert e.value.kind == "size"


def test_size_bounds():
    for bad in (b"", b"C3D1", bytes(p.MIN_PACKET_SIZE - 1), bytes(p.MAX_PACKET_SIZE + 1)):
        with pytest.raises(p.ProtocolError) as e:
            p.unpack(bad)
        assert e.value.kind == "size"
    with pytest.raises(p.ProtocolError) as e:
        p.unpack_header(b"C3D1")
    assert e.value.kind == "size"


def test_configure_length_must_match():
    data = bytearray(p.pack_configure(1, 0.0, "{}"))
    struct.pack_into("<I", data, 24, 3)  # declares 3 bytes, carries 2
    with pytest.raises(p.ProtocolError) as e:
        p.unpack_configure(recrc(data))
    assert e.value.kind == "size"


def test_payload_checks():
    command = bytearray(p.pack_command(1, 0.0, 0, (0.0,) * 3, (0.0,) * 3))
    struct.pack_into("<I", command, 20, len(p.CommandCode))  # unknown command code
    with pytest.raises(p.ProtocolError, match="unknown command code") as e:
        p.unpack_command(recrc(command))
    assert e.value.kind == "payload"
    for field, value in (("force_L2", (0.0, math.nan, 0.0)), ("t", math.inf)):
        bad = p.pack_sample(1, 0.0, 1, 0.0, 0, SAMPLE._replace(**{field: value}), APPLIED)
        with pytest.raises(p.ProtocolError, match="non-finite") as e:
            p.unpack_sample(bad)
        assert e.value.kind == "payload"
    bad = p.pack_sample(1, 0.0, 1, 0.0, 0, SAMPLE, APPLIED._replace(rates=(0.0, 0.0, -math.inf)))
    with pytest.raises(p.ProtocolError, match="non-finite"):
        p.unpack_sample(bad)
    configure = bytearray(p.pack_configure(1, 0.0, "ab"))
    configure[28] = 0xFF  # not UTF-8
    with pytest.raises(p.ProtocolError, match="UTF-8") as e:
        p.unpack_configure(recrc(configure))
    assert e.value.kind == "payload"


def test_unpacking_the_wrong_type_is_a_type_error():
    packets = every_packet()
    unpackers = {
        "configure": p.unpack_configure,
        "configure_ack": p.unpack_configure_ack,
        "command": p.unpack_command,
        "sample": p.unpack_sample,
    }
    for name, unpacker in unpackers.items():
        for other, data in packets.items():
            if other == name:
                unpacker(data)
                continue
            with pytest.raises(p.ProtocolError) as e:
                unpacker(data)
            assert e.value.kind == "type"


def test_another_version_is_read_with_its_header():
    data = p.pack_configure(9, 3.5, "{}", version=7)
    with pytest.raises(p.ProtocolError) as e:
        p.unpack(data)
    assert e.value.kind == "version"
    assert p.unpack(data, version=7) == p.ConfigurePacket(9, 3.5, p.CONFIG_VERSION, "{}")
    assert p.unpack_header(data) == p.Header(b"C3D1", 7, p.PacketType.CONFIGURE, 0, 9, 3.5)


def test_into_functions_write_in_place():
    buf = bytearray(p.SAMPLE_SIZE)
    view = memoryview(buf)
    assert p.pack_sample_into(view, 1, 2.0, 3, 4.0, 0, SAMPLE, APPLIED, (0, 0, 0)) == 164
    assert bytes(buf) == p.pack_sample(1, 2.0, 3, 4.0, 0, SAMPLE, APPLIED)
    cbuf = bytearray(p.COMMAND_SIZE)
    assert p.pack_command_into(cbuf, 1, 2.0, 0, APPLIED.steering, APPLIED.rates) == 76
    assert p.unpack_command(memoryview(cbuf)).command == APPLIED


def test_error_kinds_are_checked():
    assert issubclass(p.ProtocolError, Cobot3dError)
    assert issubclass(p.LinkFault, Cobot3dError)
    for kind in p.LINK_FAULT_KINDS:
        assert p.LinkFault(kind, "why").kind == kind
    for kind in p.PROTOCOL_ERROR_KINDS:
        assert p.ProtocolError(kind).kind == kind
    with pytest.raises(ValueError, match="LinkFault kind"):
        p.LinkFault("late")
    with pytest.raises(ValueError, match="ProtocolError kind"):
        p.ProtocolError("checksum")


@pytest.mark.parametrize("module", ["cobot3d.hw.protocol", "cobot3d.hw.udp", "cobot3d.hw.server"])
def test_every_public_name_is_documented(module):
    import importlib

    mod = importlib.import_module(module)
    assert mod.__doc__
    for name in mod.__all__:
        obj = getattr(mod, name)
        if inspect.isfunction(obj) or inspect.isclass(obj):
            assert obj.__doc__, f"{module}.{name}"
        if inspect.isclass(obj):
            for meth_name, meth in vars(obj).items():
                if inspect.isfunction(meth) and not meth_name.startswith("_"):
                    assert meth.__doc__, f"{module}.{name}.{meth_name}"


def test_link_modules_stay_light():
    """hw/ imports only types, errors, hw.base and the standard library."""
    import json
    import subprocess
    import sys

    code = (
        "import json, sys; import cobot3d.hw.udp, cobot3d.hw.server; "
        "print(json.dumps(sorted(sys.modules)))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    loaded = set(json.loads(out))
    for banned in ("numpy", "cobot3d.sim", "cobot3d.record", "cobot3d.cli", "cobot3d.robot"):
        assert not any(m == banned or m.startswith(banned + ".") for m in loaded), banned
