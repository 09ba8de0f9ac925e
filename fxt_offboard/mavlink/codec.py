"""MAVLink 2 wire codec: compiled message layouts, frame building and checking, datagram splitting.

pymavlink's generic pack/parse costs tens of microseconds per message in Python; at 250 Hz with
several messages per tick that dominates a lockstep flight. Here the wire layout of a message is
taken from pymavlink's generated class (field order, struct format, CRC_EXTRA), compiled once
into a :class:`struct.Struct`, and frames are built or checked with pymavlink's CRC (the C
``fastcrc`` when installed). Messages pymavlink lacks (ESC_STATUS in pymavlink 2.4.50) get the
same treatment from their published layout. Anything unusual on input (MAVLink 1, signed frames,
junk) is left to pymavlink (:mod:`fxt_offboard.mavlink.link`).
"""

from __future__ import annotations

import hashlib
import struct
from collections.abc import Sequence

from pymavlink.dialects.v20 import common as mavlink

__all__ = ["FastMessage", "WireMessage", "frame_v2", "check_v2", "v2_msgid", "crc16", "reset_parser",
           "split_frames", "FrameStream", "is_clean_v2", "ESC_STATUS", "MAGIC_V1", "MAGIC_V2"]

MAGIC_V1 = 0xFE
MAGIC_V2 = 0xFD
_HDR = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_SIG = struct.Struct("<BQ")
_crc_fn = getattr(mavlink, "mcrf4xx", None)


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/MCRF4XX (MAVLink's X.25 checksum)."""
    if _crc_fn is not None:
        return _crc_fn(data, crc)
    for b in data:
        tmp = b ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


class WireMessage:
    """A message decoded by the fast path, with the attributes and accessors of pymavlink's."""

    __slots__ = ("_sys", "_comp", "__dict__")
    _sys: int  # source system and component, set by FastMessage.decode
    _comp: int
    _type = ""

    def get_type(self) -> str:
        return self._type

    def get_srcSystem(self) -> int:
        return self._sys

    def get_srcComponent(self) -> int:
        return self._comp


class FastMessage:
    """The compiled wire layout of one message type.

    ``fields``: (name, number of values) in wire order; arrays are decoded as tuples, char arrays
    (``Ns`` in the format) as bytes.
    """

    def __init__(self, msg_id: int, crc_extra: int, fmt: str, name: str,
                 fields: Sequence[tuple[str, int]] = ()):
        self.id = int(msg_id)
        self.crc_extra = int(crc_extra)
        self.crc_extra_b = bytes([self.crc_extra])
        self.name = name
        self.struct = struct.Struct(fmt)
        self.size = self.struct.size
        spec = []
        i = 0
        for fname, n in fields:
            spec.append((fname, i, n))
            i += n
        self._spec = tuple(spec)

    @classmethod
    def from_class(cls, mav_cls) -> FastMessage:
        """The layout of a pymavlink message class."""
        types = dict(zip(mav_cls.fieldnames, mav_cls.fieldtypes))
        fields = []
        for fname, alen in zip(mav_cls.ordered_fieldnames, mav_cls.array_lengths):
            fields.append((fname, 1 if (alen == 0 or types[fname] == "char") else alen))
        return cls(mav_cls.id, mav_cls.crc_extra, mav_cls.unpacker.format, mav_cls.msgname, fields)

    def payload(self, *wire_values) -> bytes:
        """Pack values given in wire order (pymavlink's ``ordered_fieldnames``; arrays flattened)."""
        p = self.struct.pack(*wire_values).rstrip(b"\x00")  # MAVLink 2 payload truncation
        return p if p else b"\x00"

    def unpack(self, payload: bytes) -> tuple:
        if len(payload) < self.size:
            payload = payload + bytes(self.size - len(payload))
        return self.struct.unpack(payload[: self.size])

    def decode(self, frame: bytes) -> WireMessage:
        """A :class:`WireMessage` from an unsigned MAVLink 2 frame already CRC-checked."""
        v = self.unpack(frame[10:-2])
        m = WireMessage()
        m._type = self.name
        m._sys, m._comp = frame[5], frame[6]
        d = m.__dict__
        for fname, i, n in self._spec:
            d[fname] = v[i] if n == 1 else v[i:i + n]
        return m


# ESC_STATUS (291) is in MAVLink's common set but not in pymavlink 2.4.50's generated dialects
ESC_STATUS = FastMessage(291, 10, "<Q4i4f4fB", "ESC_STATUS",
                         (("time_usec", 1), ("rpm", 4), ("voltage", 4), ("current", 4), ("index", 1)))


def frame_v2(enc, msg: FastMessage, payload: bytes) -> bytes:
    """A MAVLink 2 frame from ``enc``'s system/component ids, advancing ``enc.seq``; signed with
    ``enc``'s key when ``enc`` signs its outgoing messages (same link id and timestamp counter)."""
    signing = enc.signing
    signed = bool(signing.sign_outgoing)
    hdr = _HDR.pack(MAGIC_V2, len(payload), 0x01 if signed else 0, 0, enc.seq, enc.srcSystem, enc.srcComponent,
                    msg.id & 0xFFFF, msg.id >> 16)
    enc.seq = (enc.seq + 1) & 0xFF
    body = hdr + payload
    frame = body + _CRC.pack(crc16(msg.crc_extra_b, crc16(body[1:])))
    if signed:
        # MAVLink 2 signature: link id, 48-bit timestamp, first 6 bytes of sha256(key + frame + both)
        tail = _SIG.pack(signing.link_id, signing.timestamp)[:7]
        signing.timestamp += 1
        frame += tail + hashlib.sha256(signing.secret_key + frame + tail).digest()[:6]
    return frame


def v2_msgid(frame: bytes) -> int:
    return frame[7] | (frame[8] << 8) | (frame[9] << 16)


def is_clean_v2(frame: bytes) -> bool:
    """A whole unsigned MAVLink 2 frame by its header (the CRC is not checked here)."""
    n = len(frame)
    return n >= 12 and frame[0] == MAGIC_V2 and not frame[2] & 0x01 and n == 12 + frame[1]


def check_v2(frame: bytes, crc_extra: int) -> bool:
    """CRC of an unsigned MAVLink 2 frame (header magic and length already checked by the caller)."""
    n = len(frame)
    if n < 12:
        return False
    c = crc16(bytes((crc_extra,)), crc16(frame[1:n - 2]))
    return c == (frame[n - 2] | (frame[n - 1] << 8))


def split_frames(data: bytes) -> list[bytes]:
    """Cut a datagram into MAVLink 1/2 frames by their headers (the one splitter for both sides).

    A piece that does not start with a magic byte, or a frame cut short, ends the walk: the rest of
    the datagram is returned as its last piece, for the robust parser to resynchronize on.
    """
    out = []
    i, n = 0, len(data)
    while i < n:
        magic = data[i]
        if magic == MAGIC_V2 and i + 10 <= n:
            ln = 12 + data[i + 1] + (13 if data[i + 2] & 0x01 else 0)
        elif magic == MAGIC_V1 and i + 6 <= n:
            ln = 8 + data[i + 1]
        else:
            out.append(data[i:])
            break
        out.append(data[i:i + ln])
        i += ln
    return out


class FrameStream:
    """Whole MAVLink 1/2 frames out of a byte stream (a serial link), so that each piece handed on
    stands alone like a datagram (:func:`split_frames` and the receiver's per-datagram rules).

    Bytes before a magic byte are junk (counted in ``junk_bytes``). A frame is released once all its
    bytes have arrived; an unsigned MAVLink 2 frame of a known message whose CRC fails was a false
    start (a magic byte inside noise): the scan resumes one byte after it, so noise on the line
    costs no real frame behind it. The buffer holds at most ``max_buffer`` bytes.
    """

    def __init__(self, max_buffer: int = 1 << 16):
        self._buf = bytearray()
        self.max_buffer = max_buffer
        self.junk_bytes = 0

    def feed(self, data: bytes) -> list[bytes]:
        buf = self._buf
        buf += data
        out: list[bytes] = []
        i, n = 0, len(buf)
        while i < n:
            j = i
            while j < n and buf[j] != MAGIC_V2 and buf[j] != MAGIC_V1:
                j += 1
            self.junk_bytes += j - i
            i = j
            if i >= n:
                break
            if buf[i] == MAGIC_V2:
                if n - i < 10:
                    break
                ln = 12 + buf[i + 1] + (13 if buf[i + 2] & 0x01 else 0)
            else:
                if n - i < 6:
                    break
                ln = 8 + buf[i + 1]
            if n - i < ln:
                break
            fr = bytes(buf[i:i + ln])
            if fr[0] == MAGIC_V2 and not fr[2] & 0x01:
                cls = mavlink.mavlink_map.get(v2_msgid(fr))
                if cls is not None and not check_v2(fr, cls.crc_extra):
                    self.junk_bytes += 1
                    i += 1
                    continue
            out.append(fr)
            i += ln
        del buf[:i]
        if len(buf) > self.max_buffer:
            self.junk_bytes += len(buf)
            buf.clear()
        return out


def reset_parser(mav) -> None:
    """Forget a pymavlink parser's partial frame (its signing state is kept).

    Over UDP every datagram stands alone: bytes left over from a truncated frame must not be glued
    to the next datagram, or a hostile datagram could swallow the next COMMAND_ACK.
    """
    mav.buf = bytearray()
    mav.buf_index = 0
    mav.expected_length = mavlink.HEADER_LEN_V1 + 2
    mav.have_prefix_error = False
