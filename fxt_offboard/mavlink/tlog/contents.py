"""An indexed tlog: every entry's position, time, source and message id, decoded on demand."""

from __future__ import annotations

import logging
import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from fxt_offboard.mavlink.tlog.format import (
    _EXTRA_ARR,
    _MAX_ID,
    _NAME_TO_ID,
    MAGIC_V2,
)
from fxt_offboard.mavlink.tlog.format import SIG_LEN as _SIG_LEN
from fxt_offboard.mavlink.tlog.format import SIGNED as _SIGNED

__all__ = ['TlogContents', 'TlogStats']

log = logging.getLogger(__name__)


@dataclass
class TlogStats:
    """What the reader found. Byte accounting: kept entries + ``bytes_skipped`` + ``truncated_tail``
    = ``bytes_total``."""

    bytes_total: int = 0
    frames_ok: int = 0  # CRC-checked frames of message ids the dialect knows
    unknown_ids: int = 0  # frames kept with ids the dialect does not know (CRC not checkable)
    bad_crc: int = 0  # frames with a sound header and boundaries but a wrong CRC (dropped)
    bytes_skipped: int = 0  # bytes in no kept entry: garbage, dropped frames
    resyncs: int = 0  # times the reader had to scan for the next entry
    truncated_tail: int = 0  # bytes of an incomplete entry at the end of the file
    frames_v1: int = 0
    frames_v2: int = 0
    signed: int = 0
    timestamps_repaired: int = 0  # kept frames whose timestamp was garbage, given their neighbour's

    @property
    def frames(self) -> int:
        """Every kept frame (known and unknown ids)."""
        return self.frames_ok + self.unknown_ids

    @property
    def clean(self) -> bool:
        """True when every byte of the file belonged to a good entry."""
        return self.bytes_skipped == 0 and self.truncated_tail == 0 and self.bad_crc == 0

    def as_dict(self) -> dict[str, int]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


_MAX_NEIGHBOUR_JUMP_US = 3 * 86400 * 10**6


def _repair_timestamps(t: np.ndarray) -> int:
    """Give a kept frame whose timestamp is days away from both neighbours (garbage read as its
    timestamp after a resync) the previous entry's timestamp, in place; returns how many."""
    n = len(t)
    if n < 2:
        return 0
    ti = t.astype(np.int64)
    d_prev = np.full(n, np.iinfo(np.int64).max)
    d_next = np.full(n, np.iinfo(np.int64).max)
    d_prev[1:] = np.abs(ti[1:] - ti[:-1])
    d_next[:-1] = np.abs(ti[:-1] - ti[1:])
    bad = (d_prev > _MAX_NEIGHBOUR_JUMP_US) & (d_next > _MAX_NEIGHBOUR_JUMP_US)
    if n >= 3:
        # neighbours that agree with each other vouch for the time base
        ok_pair = np.zeros(n, dtype=bool)
        ok_pair[1:-1] = np.abs(ti[2:] - ti[:-2]) <= _MAX_NEIGHBOUR_JUMP_US
        ok_pair[0] = ok_pair[-1] = True
        bad &= ok_pair
    idx = np.flatnonzero(bad)
    for i in idx:
        t[i] = t[i - 1] if i > 0 else t[i + 1]
    return int(len(idx))


def _wire_dtype(cls: type[Any]) -> np.dtype:
    """numpy structured dtype of a message's full payload in wire order (little endian, packed)."""
    fmt = cls.unpacker.format
    codes = {"Q": "<u8", "q": "<i8", "I": "<u4", "i": "<i4", "H": "<u2", "h": "<i2", "B": "u1", "b": "i1",
             "f": "<f4", "d": "<f8", "c": "S1"}
    tokens = re.findall(r"(\d*)([a-zA-Z?])", fmt.lstrip("<>!="))
    names = list(cls.ordered_fieldnames)
    if len(tokens) != len(names):  # pragma: no cover (generator invariant)
        raise RuntimeError(f"cannot map {cls.msgname} format {fmt!r} onto {names}")
    fields: list[tuple[str, str] | tuple[str, str, tuple[int]]] = []
    for name, (count, code) in zip(names, tokens):
        k = int(count) if count else 1
        if code == "s":
            fields.append((name, f"S{k}"))
        elif k == 1:
            fields.append((name, codes[code]))
        else:
            fields.append((name, codes[code], (k,)))
    dt = np.dtype(fields)
    if dt.itemsize != cls.unpacker.size:  # pragma: no cover (an invariant of the generated dialect)
        raise RuntimeError(f"{cls.msgname}: dtype size {dt.itemsize} != payload size {cls.unpacker.size}")
    return dt


_DTYPES: dict[int, np.dtype] = {}


def _type_ids(types: Iterable[str] | str | None) -> set[int] | None:
    """Message names -> ids (``UNKNOWN_<id>`` accepted); None stays None (all)."""
    if types is None:
        return None
    if isinstance(types, str):
        types = [types]
    ids = set()
    for name in types:
        if name in _NAME_TO_ID:
            ids.add(_NAME_TO_ID[name])
        elif name.startswith("UNKNOWN_") and name[8:].isdigit():
            ids.add(int(name[8:]))
        else:
            raise ValueError(f"unknown MAVLink message type {name!r} (not in the ardupilotmega dialect)")
    return ids


def _type_name(msgid: int) -> str:
    cls = mavlink.mavlink_map.get(msgid)
    return cls.msgname if cls is not None else f"UNKNOWN_{msgid}"


class TlogContents:
    """The index of every kept frame of a tlog, plus lazy decoding.

    Per-frame arrays (same length, file order): ``time_us`` (uint64, the entry timestamp),
    ``offset`` (int64, the frame's first byte in :attr:`data`), ``length`` (frame bytes),
    ``msgid``, ``sysid``, ``compid``, ``version`` (1 or 2), ``known`` (dialect knows the id).
    """

    def __init__(self, data: bytes, entries: np.ndarray, stats: TlogStats, path: Path | None = None,
                 types: set[int] | None = None) -> None:
        self.path = path
        self.data = data
        self.stats = stats
        self._types = types
        buf = np.frombuffer(data, dtype=np.uint8)
        e = entries.astype(np.int64, copy=False)
        n = len(e)
        if n:
            self.time_us = sliding_window_view(buf, 8)[e].copy().view(">u8").reshape(n).astype(np.uint64)
            stats.timestamps_repaired += _repair_timestamps(self.time_us)
        else:
            self.time_us = np.zeros(0, dtype=np.uint64)
        magic = buf[e + 8]
        v2 = magic == MAGIC_V2
        plen = buf[e + 9].astype(np.int64)
        if n:
            flags = np.where(v2, buf[np.minimum(e + 10, len(buf) - 1)], 0)
        else:
            flags = np.zeros(0, dtype=np.uint8)
        signed = v2 & ((flags & _SIGNED) != 0)
        self.offset = e + 8
        self.version = np.where(v2, 2, 1).astype(np.uint8)
        self.length = np.where(v2, 12 + plen + np.where(signed, _SIG_LEN, 0), 8 + plen).astype(np.int32)
        self.payload_len = plen.astype(np.int32)
        self.header_len = np.where(v2, 10, 6).astype(np.int32)
        if n:
            hi = np.minimum(e + 17, len(buf) - 1)
            mid_v2 = (buf[np.minimum(e + 15, len(buf) - 1)].astype(np.uint32)
                      | (buf[np.minimum(e + 16, len(buf) - 1)].astype(np.uint32) << 8)
                      | (buf[hi].astype(np.uint32) << 16))
            self.msgid = np.where(v2, mid_v2, buf[e + 13].astype(np.uint32)).astype(np.uint32)
            self.sysid = np.where(v2, buf[e + 13], buf[e + 11]).astype(np.uint8)
            self.compid = np.where(v2, buf[e + 14], buf[e + 12]).astype(np.uint8)
        else:
            self.msgid = np.zeros(0, dtype=np.uint32)
            self.sysid = np.zeros(0, dtype=np.uint8)
            self.compid = np.zeros(0, dtype=np.uint8)
        ids = self.msgid.astype(np.int64)
        inrange = ids <= _MAX_ID
        self.known = np.zeros(n, dtype=bool)
        self.known[inrange] = _EXTRA_ARR[ids[inrange]] >= 0
        self.signed = signed
        self._mav: mavlink.MAVLink | None = None
        self._messages: list[Any] | None = None
        self.decode_errors = 0

    # -- index queries -------------------------------------------------------------------------

    def __len__(self) -> int:
        return len(self.offset)

    @property
    def timestamps(self) -> np.ndarray:
        """Entry timestamps [s since the epoch] (float64)."""
        return self.time_us.astype(np.float64) * 1e-6

    def counts(self) -> dict[str, int]:
        """Frames per message type name (unknown ids as ``UNKNOWN_<id>``, like pymavlink)."""
        ids, cnt = np.unique(self.msgid, return_counts=True)
        return {_type_name(int(i)): int(c) for i, c in zip(ids, cnt)}

    def select(self, types: Iterable[str] | str | None = None, sysid: int | None = None,
               compid: int | None = None) -> np.ndarray:
        """Indices (file order) of the frames of ``types`` (None: all) from ``sysid``/``compid``."""
        m = np.ones(len(self), dtype=bool)
        ids = _type_ids(types)
        if ids is not None:
            m &= np.isin(self.msgid, np.fromiter(ids, dtype=np.uint32, count=len(ids)))
        if sysid is not None:
            m &= self.sysid == sysid
        if compid is not None:
            m &= self.compid == compid
        return np.flatnonzero(m)

    def frame(self, i: int) -> bytes:
        """Raw bytes of frame ``i``."""
        o = int(self.offset[i])
        return self.data[o:o + int(self.length[i])]

    # -- decoding ------------------------------------------------------------------------------

    def decode(self, i: int) -> Any | None:
        """Frame ``i`` as a pymavlink message with ``_timestamp`` [s] (None if pymavlink rejects it)."""
        if self._mav is None:
            self._mav = mavlink.MAVLink(None)
            self._mav.robust_parsing = True
        try:
            msg = self._mav.decode(bytearray(self.frame(i)))
        except mavlink.MAVError as exc:
            self.decode_errors += 1
            log.debug("frame %d not decodable: %s", i, exc)
            return None
        msg._timestamp = int(self.time_us[i]) * 1.0e-6
        return msg

    def iter_messages(self, types: Iterable[str] | str | None = None, sysid: int | None = None,
                      compid: int | None = None) -> Iterator[Any]:
        """Decode the selected frames one by one (file order)."""
        for i in self.select(types, sysid, compid).tolist():
            msg = self.decode(i)
            if msg is not None:
                yield msg

    @property
    def messages(self) -> list[Any]:
        """The frames of the types the reader was asked for (all when none), decoded (cached).

        Each is a pymavlink message; ``_timestamp`` [s], ``get_srcSystem()``, ``get_srcComponent()``.
        pymavlink's decoding costs 10-20 us per message: ask :func:`read_tlog` for ``types``, or
        use :meth:`arrays` (about 0.2 us per message) on big logs.
        """
        if self._messages is None:
            idx = self.select() if self._types is None else np.flatnonzero(
                np.isin(self.msgid, np.fromiter(self._types, dtype=np.uint32, count=len(self._types))))
            self._messages = [m for m in map(self.decode, idx.tolist()) if m is not None]
        return self._messages

    def arrays(self, msg_type: str, sysid: int | None = None, compid: int | None = None,
               index: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Decode every frame of one known message type at once into numpy arrays.

        Returns field name -> array (N,) or (N, k) for array fields (native wire types: float32
        stays float32; char arrays are numpy bytes, NUL-stripped), plus ``_index`` (frame indices),
        ``_time_us`` (entry timestamps), ``_sysid`` and ``_compid``. MAVLink 2 payload truncation
        is undone by zero padding, exactly as pymavlink does. ``index`` restricts to given frames.
        """
        mid = next(iter(_type_ids([msg_type]) or ()))
        cls = mavlink.mavlink_map.get(mid)
        if cls is None:
            raise ValueError(f"{msg_type}: no layout for an unknown message id")
        dt = _DTYPES.get(mid)
        if dt is None:
            dt = _DTYPES[mid] = _wire_dtype(cls)
        idx = self.select(msg_type, sysid, compid) if index is None else np.asarray(index, dtype=np.int64)
        size = dt.itemsize
        m = len(idx)
        raw = np.zeros((m, size), dtype=np.uint8)
        if m:
            buf = np.frombuffer(self.data, dtype=np.uint8)
            start = self.offset[idx] + self.header_len[idx]
            plen = self.payload_len[idx]
            for p in np.unique(plen).tolist():
                if p == 0:
                    continue
                g = np.flatnonzero(plen == p)
                k = min(p, size)
                raw[g, :k] = sliding_window_view(buf, p)[start[g]][:, :k]
        rec = raw.view(dt).reshape(m)
        assert dt.names is not None  # a structured dtype (_wire_dtype)
        out: dict[str, np.ndarray] = {name: rec[name].copy() for name in dt.names}
        out["_index"] = idx
        out["_time_us"] = self.time_us[idx]
        out["_sysid"] = self.sysid[idx]
        out["_compid"] = self.compid[idx]
        return out

    def __repr__(self) -> str:
        src = str(self.path) if self.path is not None else "<bytes>"
        return f"TlogContents({src!r}, {len(self)} frames, stats={self.stats})"


