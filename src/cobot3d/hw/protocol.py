"""The robot link's packet format: a runner and a plant (a separate process, a motor board)
exchanging fixed-layout, little-endian, CRC-checked UDP datagrams.

The format is specified byte by byte in ``docs/protocol.md``; this module is its one
implementation in Python (both ends: :mod:`cobot3d.hw.udp` and :mod:`cobot3d.hw.server`).

Every packet starts with the same 20-byte header and ends with a CRC-32::

    magic  "C3D1"   4 bytes
    version         uint16   (PROTOCOL_VERSION)
    type            uint8    (PacketType)
    flags           uint8    (reserved: sent 0, ignored)
    seq             uint32   (the sender's packet counter)
    t_send          float64  (the sender's monotonic clock at sending, s)
    … payload …
    crc             uint32   (zlib.crc32 of every byte before it)

Responses (CONFIGURE_ACK, SAMPLE) follow the header with the echo of the request's ``seq``
(uint32) and ``t_send`` (float64). Sizes are fixed per type (:data:`COMMAND_SIZE`,
:data:`SAMPLE_SIZE`, :data:`CONFIGURE_ACK_SIZE`); CONFIGURE alone carries a length
(``CONFIGURE_OVERHEAD + n`` bytes for ``n`` ≤ :data:`MAX_CONFIG_BYTES` bytes of UTF-8 JSON).

Unpacking checks, in this order: the datagram's size bounds, the CRC, the magic, the
version, the type, the type's exact size, the payload's values. A failure raises
:class:`ProtocolError` with ``kind`` naming the first check that failed. The CRC comes
before the header fields so that any corrupted byte is reported as ``"crc"``.

The hot path (one COMMAND and one SAMPLE per control period) uses precompiled
:class:`struct.Struct` objects and ``*_into`` functions that write into a pre-allocated
buffer: no allocation beyond the unpacked values.
"""

from __future__ import annotations

import struct
import zlib
from enum import IntEnum
from math import isfinite
from typing import NamedTuple

from cobot3d.errors import LINK_FAULT_KINDS, Cobot3dError, LinkFault
from cobot3d.types import RawSample, SteeringCommand, Vec3

__all__ = [
    "COMMAND_SIZE",
    "CONFIGURE_ACK_SIZE",
    "CONFIGURE_OVERHEAD",
    "CONFIG_VERSION",
    "HEADER_SIZE",
    "LINK_FAULT_KINDS",
    "MAGIC",
    "MAX_CONFIG_BYTES",
    "MAX_MESSAGE_BYTES",
    "MAX_PACKET_SIZE",
    "MIN_PACKET_SIZE",
    "PROTOCOL_ERROR_KINDS",
    "PROTOCOL_VERSION",
    "SAMPLE_SIZE",
    "AckCode",
    "CommandCode",
    "CommandPacket",
    "ConfigureAckPacket",
    "ConfigurePacket",
    "Header",
    "LinkFault",
    "PacketType",
    "ProtocolError",
    "SamplePacket",
    "pack_command",
    "pack_command_into",
    "pack_configure",
    "pack_configure_ack",
    "pack_sample",
    "pack_sample_into",
    "unpack",
    "unpack_command",
    "unpack_configure",
    "unpack_configure_ack",
    "unpack_header",
    "unpack_sample",
]

MAGIC = b"C3D1"
#: The packet layout's version (header field ``version``). The 20-byte header's layout is
#: the same in every version, so that a peer can always answer "wrong version".
PROTOCOL_VERSION = 1
#: The version of the CONFIGURE payload's JSON schema (the plant refuses others).
CONFIG_VERSION = 1
#: Largest UTF-8 JSON configuration carried by one CONFIGURE packet (bytes).
MAX_CONFIG_BYTES = 60_000
#: Size of the CONFIGURE_ACK's message field (UTF-8, zero-padded).
MAX_MESSAGE_BYTES = 1024

PROTOCOL_ERROR_KINDS = ("crc", "magic", "version", "size", "type", "payload")


class ProtocolError(Cobot3dError):
    """A datagram that is not a valid packet.

    ``kind`` names the first check that failed: ``"size"`` (datagram length outside the
    bounds, or not the type's size), ``"crc"`` (the checksum does not match: any corrupted
    byte), ``"magic"``, ``"version"`` (another protocol version), ``"type"`` (an unknown
    packet type, or not the type asked for) or ``"payload"`` (a field value outside its
    range: an unknown command code, invalid UTF-8, a non-finite sample value).
    """

    def __init__(self, kind: str, message: str = "") -> None:
        if kind not in PROTOCOL_ERROR_KINDS:
            raise ValueError(f"ProtocolError kind {kind!r}: must be one of {PROTOCOL_ERROR_KINDS}")
        super().__init__(f"{kind}: {message}" if message else kind)
        self.kind = kind


class PacketType(IntEnum):
    """The header's ``type`` byte."""

    CONFIGURE = 1  #: runner → plant: the JSON configuration (starts a session)
    CONFIGURE_ACK = 2  #: plant → runner: configuration accepted or refused
    COMMAND = 3  #: runner → plant: one per control period
    SAMPLE = 4  #: plant → runner: the answer to each COMMAND


class CommandCode(IntEnum):
    """What a COMMAND asks the plant to do (the plant answers every one with a SAMPLE)."""

    NORMAL = 0  #: apply the steering command (RobotIO.write); the plant advances one period
    SAFE_LOCK = 1  #: enter the safe state LOCK (steering fields ignored)
    SAFE_HOLD = 2  #: enter the safe state HOLD (steering fields ignored)
    REARM = 3  #: leave the safe state
    HOME = 4  #: homing; the SAMPLE's ``home_offsets`` carry the result
    STOP = 5  #: end the session (the plant deactivates and closes its device)
    POLL = 6  #: nothing applied, the plant does not advance: just sample
    ACTIVATE = 7  #: enable the drives again after DEACTIVATE
    DEACTIVATE = 8  #: disable the drives (the session stays open)


class AckCode(IntEnum):
    """The CONFIGURE_ACK's result code."""

    OK = 0  #: configured and activated; COMMANDs may follow
    CONFIG_ERROR = 1  #: the configuration was refused (the message says why)
    VERSION = 2  #: unsupported protocol or configuration version
    INTERNAL = 3  #: the plant failed while configuring (the message says how)
    NO_SESSION = 4  #: a COMMAND arrived while no session is open (answer to that COMMAND)


class Header(NamedTuple):
    """The 20 bytes every packet starts with."""

    magic: bytes
    version: int
    type: int
    flags: int
    seq: int
    t_send: float


class ConfigurePacket(NamedTuple):
    """CONFIGURE: the runner's configuration (UTF-8 JSON text) and its schema version."""

    seq: int
    t_send: float
    config_version: int
    config_json: str


class ConfigureAckPacket(NamedTuple):
    """CONFIGURE_ACK: the plant's answer to a CONFIGURE (or to a COMMAND without session)."""

    seq: int
    t_send: float
    echo_seq: int
    echo_t: float
    code: int
    config_version: int
    message: str


class CommandPacket(NamedTuple):
    """COMMAND: what to do this period (``code``) and the steering command to apply."""

    seq: int
    t_send: float
    code: int
    command: SteeringCommand


class SamplePacket(NamedTuple):
    """SAMPLE: the plant's sample after applying a COMMAND.

    ``code`` echoes the command code applied; ``applied`` is the command the plant actually
    applied (for codes other than NORMAL: the last one applied, zeros before any);
    ``home_offsets`` the encoder zero offsets set by the last HOME (zeros before).
    """

    seq: int
    t_send: float
    echo_seq: int
    echo_t: float
    code: int
    sample: RawSample
    applied: SteeringCommand
    home_offsets: tuple[int, int, int]


# ---- layouts (docs/protocol.md has the byte tables) ------------------------------------

_HEADER = struct.Struct("<4sHBBId")  # magic, version, type, flags, seq, t_send
_CRC = struct.Struct("<I")
# header, config_version, reserved, length; then `length` bytes of JSON; then the CRC
_CONFIGURE = struct.Struct("<4sHBBIdHHI")
# header, echo_seq, echo_t, code, config_version, message length, reserved, message
_ACK = struct.Struct(f"<4sHBBIdIdHHHH{MAX_MESSAGE_BYTES}s")
# header, code, steering ×3, rates ×3
_COMMAND = struct.Struct("<4sHBBIdI6d")
# header, echo_seq, echo_t, t, sample_seq, status, joint ×3, steering counts ×3,
# home offsets ×3, code, force_L2 ×3, applied steering ×3, applied rates ×3
_SAMPLE = struct.Struct("<4sHBBIdIddII3i3i3iI9d")

HEADER_SIZE = _HEADER.size  # 20
CONFIGURE_OVERHEAD = _CONFIGURE.size + _CRC.size  # 32 (+ the JSON's length)
CONFIGURE_ACK_SIZE = _ACK.size + _CRC.size  # 1068
COMMAND_SIZE = _COMMAND.size + _CRC.size  # 76
SAMPLE_SIZE = _SAMPLE.size + _CRC.size  # 164
MIN_PACKET_SIZE = HEADER_SIZE + _CRC.size  # 24
MAX_PACKET_SIZE = CONFIGURE_OVERHEAD + MAX_CONFIG_BYTES  # 60032

_T_CONFIGURE = int(PacketType.CONFIGURE)
_T_ACK = int(PacketType.CONFIGURE_ACK)
_T_COMMAND = int(PacketType.COMMAND)
_T_SAMPLE = int(PacketType.SAMPLE)
_FIXED_SIZE = {_T_ACK: CONFIGURE_ACK_SIZE, _T_COMMAND: COMMAND_SIZE, _T_SAMPLE: SAMPLE_SIZE}
_N_COMMAND_CODES = len(CommandCode)
_U32 = 0xFFFFFFFF

Buffer = bytes | bytearray | memoryview


def _crc_into(buf: bytearray | memoryview, body_size: int) -> int:
    """Append the CRC of ``buf[:body_size]`` at ``body_size``; return the packet size."""
    _CRC.pack_into(buf, body_size, zlib.crc32(memoryview(buf)[:body_size]))
    return body_size + 4


def _verify(data: Buffer, version: int) -> int:
    """Check size bounds, CRC, magic, version and type; return the packet type."""
    n = len(data)
    if n < MIN_PACKET_SIZE or n > MAX_PACKET_SIZE:
        raise ProtocolError("size", f"{n} bytes: a packet has {MIN_PACKET_SIZE}..{MAX_PACKET_SIZE}")
    (crc,) = _CRC.unpack_from(data, n - 4)
    if zlib.crc32(memoryview(data)[: n - 4]) != crc:
        raise ProtocolError("crc", f"checksum mismatch in a {n}-byte datagram")
    magic, ver, ptype, _flags, _seq, _t = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ProtocolError("magic", f"{bytes(magic)!r} is not {MAGIC!r}")
    if ver != version:
        raise ProtocolError("version", f"protocol version {ver}, expected {version}")
    if ptype != _T_CONFIGURE and ptype not in _FIXED_SIZE:
        raise ProtocolError("type", f"unknown packet type {ptype}")
    size = _FIXED_SIZE.get(ptype)
    if size is not None and n != size:
        raise ProtocolError("size", f"{PacketType(ptype).name} of {n} bytes: must be {size}")
    return int(ptype)


def _expect(data: Buffer, ptype: int, version: int) -> None:
    got = _verify(data, version)
    if got != ptype:
        raise ProtocolError(
            "type", f"a {PacketType(got).name} packet where {PacketType(ptype).name} was expected"
        )


def unpack_header(data: Buffer) -> Header:
    """The header fields of a datagram, unchecked except for its length (for replying to a
    packet of another version: the header layout is the same in every version)."""
    if len(data) < MIN_PACKET_SIZE:
        raise ProtocolError("size", f"{len(data)} bytes: a packet has at least {MIN_PACKET_SIZE}")
    magic, ver, ptype, flags, seq, t = _HEADER.unpack_from(data)
    return Header(bytes(magic), ver, ptype, flags, seq, t)


# ---- CONFIGURE ---------------------------------------------------------------------------


def pack_configure(
    seq: int,
    t_send: float,
    config_json: str | bytes,
    config_version: int = CONFIG_VERSION,
    *,
    version: int = PROTOCOL_VERSION,
) -> bytes:
    """A CONFIGURE packet carrying ``config_json`` (≤ :data:`MAX_CONFIG_BYTES` UTF-8 bytes)."""
    payload = config_json.encode("utf-8") if isinstance(config_json, str) else bytes(config_json)
    n = len(payload)
    if n > MAX_CONFIG_BYTES:
        raise ProtocolError("size", f"configuration of {n} bytes: at most {MAX_CONFIG_BYTES}")
    buf = bytearray(CONFIGURE_OVERHEAD + n)
    _CONFIGURE.pack_into(buf, 0, MAGIC, version, _T_CONFIGURE, 0, seq, t_send, config_version, 0, n)
    buf[_CONFIGURE.size : _CONFIGURE.size + n] = payload
    _crc_into(buf, _CONFIGURE.size + n)
    return bytes(buf)


def unpack_configure(data: Buffer, version: int = PROTOCOL_VERSION) -> ConfigurePacket:
    """Check and decode a CONFIGURE packet."""
    _expect(data, _T_CONFIGURE, version)
    return _decode_configure(data)


def _decode_configure(data: Buffer) -> ConfigurePacket:
    n = len(data)
    if n < CONFIGURE_OVERHEAD:
        raise ProtocolError("size", f"CONFIGURE of {n} bytes: at least {CONFIGURE_OVERHEAD}")
    _m, _v, _t, _f, seq, t_send, config_version, _r, length = _CONFIGURE.unpack_from(data)
    if n != CONFIGURE_OVERHEAD + length:
        raise ProtocolError(
            "size", f"CONFIGURE of {n} bytes declares {length} bytes of configuration"
        )
    start = _CONFIGURE.size
    try:
        text = bytes(data[start : start + length]).decode("utf-8")
    except UnicodeDecodeError as e:
        raise ProtocolError("payload", f"configuration is not UTF-8: {e}") from None
    return ConfigurePacket(seq, t_send, config_version, text)


# ---- CONFIGURE_ACK -----------------------------------------------------------------------


def _encode_message(message: str) -> bytes:
    raw = message.encode("utf-8")
    if len(raw) > MAX_MESSAGE_BYTES:  # cut on a character boundary
        raw = raw[:MAX_MESSAGE_BYTES].decode("utf-8", errors="ignore").encode("utf-8")
    return raw


def pack_configure_ack(
    seq: int,
    t_send: float,
    echo_seq: int,
    echo_t: float,
    code: int,
    message: str = "",
    config_version: int = CONFIG_VERSION,
    *,
    version: int = PROTOCOL_VERSION,
) -> bytes:
    """A CONFIGURE_ACK; ``message`` is cut to :data:`MAX_MESSAGE_BYTES` UTF-8 bytes."""
    raw = _encode_message(message)
    buf = bytearray(CONFIGURE_ACK_SIZE)
    _ACK.pack_into(
        buf,
        0,
        MAGIC,
        version,
        _T_ACK,
        0,
        seq,
        t_send,
        echo_seq,
        echo_t,
        int(code),
        config_version,
        len(raw),
        0,
        raw,
    )
    _crc_into(buf, _ACK.size)
    return bytes(buf)


def unpack_configure_ack(data: Buffer, version: int = PROTOCOL_VERSION) -> ConfigureAckPacket:
    """Check and decode a CONFIGURE_ACK packet."""
    _expect(data, _T_ACK, version)
    return _decode_configure_ack(data)


def _decode_configure_ack(data: Buffer) -> ConfigureAckPacket:
    (_m, _v, _t, _f, seq, t_send, echo_seq, echo_t, code, config_version, length, _r, raw) = (
        _ACK.unpack_from(data)
    )
    if length > MAX_MESSAGE_BYTES:
        raise ProtocolError("payload", f"message length {length} > {MAX_MESSAGE_BYTES}")
    if code >= len(AckCode):
        raise ProtocolError("payload", f"unknown CONFIGURE_ACK code {code}")
    try:
        message = raw[:length].decode("utf-8")
    except UnicodeDecodeError as e:
        raise ProtocolError("payload", f"message is not UTF-8: {e}") from None
    return ConfigureAckPacket(seq, t_send, echo_seq, echo_t, code, config_version, message)


# ---- COMMAND (hot path) ------------------------------------------------------------------


def pack_command_into(
    buf: bytearray | memoryview,
    seq: int,
    t_send: float,
    code: int,
    steering: Vec3,
    rates: Vec3,
    version: int = PROTOCOL_VERSION,
) -> int:
    """Write a COMMAND packet into ``buf`` (≥ :data:`COMMAND_SIZE` bytes); return its size."""
    s0, s1, s2 = steering
    r0, r1, r2 = rates
    _COMMAND.pack_into(
        buf, 0, MAGIC, version, _T_COMMAND, 0, seq, t_send, code, s0, s1, s2, r0, r1, r2
    )
    return _crc_into(buf, _COMMAND.size)


def pack_command(
    seq: int,
    t_send: float,
    code: int,
    steering: Vec3,
    rates: Vec3,
    *,
    version: int = PROTOCOL_VERSION,
) -> bytes:
    """A COMMAND packet (see :func:`pack_command_into` for the allocation-free form)."""
    buf = bytearray(COMMAND_SIZE)
    pack_command_into(buf, seq, t_send, code, steering, rates, version)
    return bytes(buf)


def unpack_command(data: Buffer, version: int = PROTOCOL_VERSION) -> CommandPacket:
    """Check and decode a COMMAND packet (its floats are passed on as they are: the plant's
    RobotIO never applies a non-finite command)."""
    _expect(data, _T_COMMAND, version)
    return _decode_command(data)


def _decode_command(data: Buffer) -> CommandPacket:
    _m, _v, _t, _f, seq, t_send, code, s0, s1, s2, r0, r1, r2 = _COMMAND.unpack_from(data)
    if code >= _N_COMMAND_CODES:
        raise ProtocolError("payload", f"unknown command code {code}")
    return CommandPacket(seq, t_send, code, SteeringCommand((s0, s1, s2), (r0, r1, r2)))


# ---- SAMPLE (hot path) -------------------------------------------------------------------


def pack_sample_into(
    buf: bytearray | memoryview,
    seq: int,
    t_send: float,
    echo_seq: int,
    echo_t: float,
    code: int,
    sample: RawSample,
    applied: SteeringCommand,
    home_offsets: tuple[int, int, int],
    version: int = PROTOCOL_VERSION,
) -> int:
    """Write a SAMPLE packet into ``buf`` (≥ :data:`SAMPLE_SIZE` bytes); return its size.

    ``sample.seq`` is sent modulo 2³²; ``status`` as uint32.
    """
    j0, j1, j2 = sample.joint_counts
    c0, c1, c2 = sample.steering_counts
    h0, h1, h2 = home_offsets
    f0, f1, f2 = sample.force_L2
    a0, a1, a2 = applied.steering
    r0, r1, r2 = applied.rates
    _SAMPLE.pack_into(
        buf,
        0,
        MAGIC,
        version,
        _T_SAMPLE,
        0,
        seq,
        t_send,
        echo_seq,
        echo_t,
        sample.t,
        sample.seq & _U32,
        sample.status & _U32,
        j0,
        j1,
        j2,
        c0,
        c1,
        c2,
        h0,
        h1,
        h2,
        code,
        f0,
        f1,
        f2,
        a0,
        a1,
        a2,
        r0,
        r1,
        r2,
    )
    return _crc_into(buf, _SAMPLE.size)


def pack_sample(
    seq: int,
    t_send: float,
    echo_seq: int,
    echo_t: float,
    code: int,
    sample: RawSample,
    applied: SteeringCommand,
    home_offsets: tuple[int, int, int] = (0, 0, 0),
    *,
    version: int = PROTOCOL_VERSION,
) -> bytes:
    """A SAMPLE packet (see :func:`pack_sample_into` for the allocation-free form)."""
    buf = bytearray(SAMPLE_SIZE)
    pack_sample_into(
        buf, seq, t_send, echo_seq, echo_t, code, sample, applied, home_offsets, version
    )
    return bytes(buf)


def unpack_sample(data: Buffer, version: int = PROTOCOL_VERSION) -> SamplePacket:
    """Check and decode a SAMPLE packet; a non-finite time, force or applied value is a
    ``"payload"`` error (a plant never reports one)."""
    _expect(data, _T_SAMPLE, version)
    return _decode_sample(data)


def _decode_sample(data: Buffer) -> SamplePacket:
    v = _SAMPLE.unpack_from(data)
    t = v[8]
    # 10 floats: t, force ×3, applied ×6. Their sum minus itself is 0.0 unless one of them
    # is NaN or ±inf, or the sum overflows: then (only) each one is checked.
    total = t + v[21] + v[22] + v[23] + v[24] + v[25] + v[26] + v[27] + v[28] + v[29]
    if total - total != 0.0 and not all(map(isfinite, (t, *v[21:30]))):
        raise ProtocolError("payload", "non-finite value in a SAMPLE")
    code = v[20]
    if code >= _N_COMMAND_CODES:
        raise ProtocolError("payload", f"unknown command code {code}")
    sample = RawSample(
        t, v[9], (v[11], v[12], v[13]), (v[14], v[15], v[16]), (v[21], v[22], v[23]), v[10]
    )
    applied = SteeringCommand((v[24], v[25], v[26]), (v[27], v[28], v[29]))
    return SamplePacket(v[4], v[5], v[6], v[7], code, sample, applied, (v[17], v[18], v[19]))


# ---- any packet --------------------------------------------------------------------------


def unpack(
    data: Buffer, version: int = PROTOCOL_VERSION
) -> ConfigurePacket | ConfigureAckPacket | CommandPacket | SamplePacket:
    """Check and decode a packet of any type."""
    ptype = _verify(data, version)
    if ptype == _T_COMMAND:
        return _decode_command(data)
    if ptype == _T_SAMPLE:
        return _decode_sample(data)
    if ptype == _T_ACK:
        return _decode_configure_ack(data)
    return _decode_configure(data)
