"""The tlog reader: index any tlog, damaged or not, without decoding it (see the package docstring)."""

from __future__ import annotations

import bisect
import logging
import os
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from fxt_offboard.mavlink.tlog.contents import TlogContents, TlogStats, _type_ids
from fxt_offboard.mavlink.tlog.format import (
    _CRC_FN,
    _CRC_T,
    _CRC_T_LIST,
    _DEFAULT_MAX_JUMP_S,
    _EPOCH_MAX_US,
    _EPOCH_MIN_US,
    _EXTRA,
    _EXTRA_ARR,
    _MAX_ID,
    MAGIC_V1,
    MAGIC_V2,
)
from fxt_offboard.mavlink.tlog.format import SIG_LEN as _SIG_LEN
from fxt_offboard.mavlink.tlog.format import SIGNED as _SIGNED
from fxt_offboard.mavlink.tlog.format import TS as _TS

__all__ = ['TlogReader', 'read_tlog']

log = logging.getLogger(__name__)

# status codes of one probed entry
_OK, _UNKNOWN, _BAD_CRC, _NOMAGIC, _BADFLAGS, _TRUNC = range(6)
# why a batch walk stopped
_W_EOF, _W_LIMIT, _W_STOP = range(3)


class TlogReader:
    """Parser of one tlog (a path or its bytes). See the module docstring for the recovery rules.

    Args:
        source: a file path, or the file's bytes.
        types: message names that :attr:`TlogContents.messages` will decode (None: all). Every
            frame is indexed regardless.
        max_time_jump_s: a resynchronisation candidate whose timestamp differs from the last good
            entry's by more than this needs a second valid frame behind it to be believed.
    """

    def __init__(self, source: str | os.PathLike[str] | bytes | bytearray | memoryview,
                 types: Iterable[str] | str | None = None,
                 max_time_jump_s: float = _DEFAULT_MAX_JUMP_S) -> None:
        if isinstance(source, (bytes, bytearray, memoryview)):
            self.path: Path | None = None
            self._data: bytes | None = bytes(source)
        else:
            self.path = Path(source)
            self._data = None
        self.types = _type_ids(types)
        self.max_jump_us = int(max_time_jump_s * 1e6)

    def __iter__(self) -> Iterator[Any]:
        """Decoded messages of the requested types, file order."""
        return iter(self.read().messages)

    def read(self) -> TlogContents:
        """Index the whole log. Never raises on malformed content (only on I/O errors)."""
        t0 = time.perf_counter()
        if self._data is not None:
            data = self._data
        elif self.path is not None:
            data = self.path.read_bytes()
        else:  # (the constructor sets one of the two)
            raise ValueError("a tlog reader with neither bytes nor a path")
        self._d = data
        self._n = len(data)
        self._stats = TlogStats(bytes_total=len(data))
        self._last_entry = -1  # offset of the last kept entry (for timestamp plausibility)
        chunks = self._scan()
        entries = np.concatenate(chunks) if chunks else np.zeros(0, dtype=np.int64)
        contents = TlogContents(data, entries, self._stats, self.path, self.types)
        st = self._stats
        st.frames_ok = int(np.count_nonzero(contents.known))
        st.unknown_ids = len(contents) - st.frames_ok
        st.frames_v2 = int(np.count_nonzero(contents.version == 2))
        st.frames_v1 = len(contents) - st.frames_v2
        st.signed = int(np.count_nonzero(contents.signed))
        kept = int(contents.length.sum()) + 8 * len(contents)
        if kept + st.bytes_skipped + st.truncated_tail != st.bytes_total:  # pragma: no cover (invariant)
            log.error("tlog byte accounting off: kept %d + skipped %d + tail %d != %d", kept,
                      st.bytes_skipped, st.truncated_tail, st.bytes_total)
        name = str(self.path) if self.path is not None else "<bytes>"
        if not st.clean:  # (no frame at all is not a damaged tlog but no tlog: the caller says so, INFO here)
            log.log(logging.WARNING if st.frames else logging.INFO,
                    "%s: %d frames kept; skipped %d bytes in %d resyncs, %d bad CRC, %d-byte truncated tail",
                    name, st.frames, st.bytes_skipped, st.resyncs, st.bad_crc, st.truncated_tail)
        log.debug("%s: %d frames indexed in %.3f s", name, len(contents), time.perf_counter() - t0)
        del self._d
        return contents

    # -- scanning ------------------------------------------------------------------------------

    def _scan(self) -> list[np.ndarray]:
        """Alternate fast batch walks over good stretches with careful recovery at anomalies."""
        n = self._n
        pos = 0
        chunk = 256
        out: list[np.ndarray] = []
        while pos < n:
            offs, stop, why = self._walk(pos, chunk)
            if offs:
                ok = self._validate(offs)
                i, m = 0, len(offs)
                left_chain = False
                while True:
                    bad = np.flatnonzero(~ok[i:])
                    j = i + int(bad[0]) if len(bad) else m
                    if j > i:
                        out.append(np.asarray(offs[i:j], dtype=np.int64))
                        self._last_entry = offs[j - 1]
                    if j == m:
                        break
                    pos = self._recover(offs[j], out)
                    # a corrupt frame with a sound header leaves the walk aligned: carry on with it
                    i = bisect.bisect_left(offs, pos, j + 1)
                    if i >= m or offs[i] != pos:
                        left_chain = True
                        break
                if left_chain:  # recovery left the walked chain: walk again from where it got to
                    chunk = max(64, chunk // 4)
                    continue
            pos = stop
            if why == _W_EOF:
                break
            if why == _W_LIMIT:
                chunk = min(chunk * 4, 1 << 16)
                continue
            pos = self._recover(pos, out)
            chunk = max(64, chunk // 4)
        return out

    def _walk(self, pos: int, limit: int) -> tuple[list[int], int, int]:
        """Follow header lengths from ``pos`` for up to ``limit`` entries (no CRC yet).

        Returns the entry offsets, where the walk stopped and why (end of file, limit, or an entry
        that is not a complete frame: no magic byte or running past the end).
        """
        d = self._d
        n = self._n
        lim = n - 16  # the shortest entry (MAVLink 1, empty payload) has 16 bytes
        offs: list[int] = []
        ap = offs.append
        off = pos
        why = _W_LIMIT
        for _ in range(limit):  # hot loop: only the last entry can overrun the file (checked below)
            if off > lim:
                why = _W_EOF if off == n else _W_STOP
                break
            m = d[off + 8]
            if m == 253:
                ap(off)
                off += 20 + d[off + 9] + (13 if d[off + 10] & 1 else 0)
            elif m == 254:
                ap(off)
                off += 16 + d[off + 9]
            else:
                why = _W_STOP
                break
        if off > n:
            off = offs.pop()
            why = _W_STOP
        elif why == _W_LIMIT and off == n:
            why = _W_EOF
        return offs, off, why

    def _validate(self, offs: list[int]) -> np.ndarray:
        """Which walked entries are good: CRC-valid, or of an unknown id with a timestamp close to
        the previous entry's (bool array)."""
        buf = np.frombuffer(self._d, dtype=np.uint8)
        e = np.asarray(offs, dtype=np.int64)
        last = len(buf) - 1
        magic = buf[e + 8]
        plen = buf[e + 9].astype(np.int64)
        v2 = magic == MAGIC_V2
        flags = np.where(v2, buf[e + 10], 0)  # every walked entry has >= 16 bytes
        hi = buf[np.minimum(e + 16, last)].astype(np.int64) << 8  # a final 16-byte v1 entry ends at e+15
        hi |= buf[np.minimum(e + 17, last)].astype(np.int64) << 16
        mid = np.where(v2, buf[e + 15].astype(np.int64) | hi, buf[e + 13].astype(np.int64))
        extra = np.full(len(e), -1, dtype=np.int64)
        inr = mid <= _MAX_ID
        extra[inr] = _EXTRA_ARR[mid[inr]]
        known = extra >= 0
        start = e + 9
        cend = np.where(v2, e + 18 + plen, e + 14 + plen)
        rx = buf[cend].astype(np.int64) | (buf[cend + 1].astype(np.int64) << 8)
        crc = _crc_batch(self._d, buf, start, cend)
        crc = (crc >> 8) ^ _CRC_T[(crc ^ np.where(known, extra, 0)) & 0xFF].astype(np.int64)
        good_flags = (flags.astype(np.int64) & 0xFE) == 0  # only the "signed" incompat flag is defined
        ok = good_flags & known & (crc == rx)
        unk = good_flags & ~known
        if unk.any():
            # an unknown id has no CRC to check: believe it when its timestamp is close to the
            # previous entry's (random bytes pass that with odds ~1e-8)
            ts = sliding_window_view(buf, 8)[e].copy().view(">u8").reshape(len(e)).astype(np.int64)
            prev = np.empty_like(ts)
            prev[1:] = ts[:-1]
            prev[0] = _TS.unpack_from(self._d, self._last_entry)[0] if self._last_entry >= 0 else -1
            plausible = np.abs(ts - prev) <= self.max_jump_us
            if prev[0] < 0:
                plausible[0] = _EPOCH_MIN_US <= ts[0] <= _EPOCH_MAX_US
            ok |= unk & plausible
        return ok

    def _probe(self, e: int) -> tuple[int, int]:
        """Status and end offset of the entry starting at ``e``."""
        d = self._d
        n = self._n
        if e + 9 > n:
            return _TRUNC, n
        m = d[e + 8]
        if m == MAGIC_V2:
            if e + 11 > n:
                return _TRUNC, n
            flags = d[e + 10]
            if flags & ~_SIGNED & 0xFF:
                return _BADFLAGS, e + 9
            plen = d[e + 9]
            end = e + 20 + plen + (_SIG_LEN if flags & _SIGNED else 0)
            if end > n:
                return _TRUNC, n
            mid = d[e + 15] | (d[e + 16] << 8) | (d[e + 17] << 16)
            cend = e + 18 + plen
        elif m == MAGIC_V1:
            if e + 10 > n:
                return _TRUNC, n
            plen = d[e + 9]
            end = e + 16 + plen
            if end > n:
                return _TRUNC, n
            mid = d[e + 13]
            cend = e + 14 + plen
        else:
            return _NOMAGIC, e + 9
        extra = _EXTRA.get(mid)
        if extra is None:
            return _UNKNOWN, end
        crc = _crc_one(d, e + 9, cend, extra)
        return (_OK if crc == d[cend] | (d[cend + 1] << 8) else _BAD_CRC), end

    def _ts_close(self, e: int, ref: int) -> bool:
        """Timestamp of entry ``e`` within ``max_time_jump_s`` of entry ``ref``'s (``ref < 0``: of the
        last kept entry; with none yet, inside the years 2000-2100)."""
        if ref < 0:
            ref = self._last_entry
        t = _TS.unpack_from(self._d, e)[0]
        if ref >= 0:
            return abs(t - _TS.unpack_from(self._d, ref)[0]) <= self.max_jump_us
        return _EPOCH_MIN_US <= t <= _EPOCH_MAX_US

    def _vouched(self, e: int, ref: int) -> bool:
        """True if the entry at ``e``, following entry ``ref``, is good: CRC-valid, or an unknown id
        with a timestamp close to ``ref``'s."""
        st, _ = self._probe(e)
        return st == _OK or (st == _UNKNOWN and self._ts_close(e, ref))

    def _good_inside(self, e: int, end: int) -> bool:
        """True if a CRC-valid entry with a plausible timestamp starts strictly inside ``(e, end)``."""
        d = self._d
        for magic in (b"\xfd", b"\xfe"):
            p = d.find(magic, e + 9, end + 8)
            while p >= 0:
                if self._probe(p - 8)[0] == _OK and self._ts_close(p - 8, -1):
                    return True
                p = d.find(magic, p + 1, end + 8)
        return False

    def _recover(self, pos: int, out: list[np.ndarray]) -> int:
        """Deal with the entry boundary ``pos`` that the batch walk could not accept; return where to
        continue (every byte before it is kept, skipped or counted as the truncated tail)."""
        st, end = self._probe(pos)
        n = self._n
        if st == _OK or (st == _UNKNOWN and self._ts_close(pos, -1)):
            out.append(np.asarray([pos], dtype=np.int64))
            self._last_entry = pos
            return end
        if st == _BAD_CRC and self._ts_close(pos, -1) and (end == n or self._vouched(end, pos)):
            # sound timestamp, header and boundaries, corrupt content: drop just this frame
            self._stats.bad_crc += 1
            self._stats.bytes_skipped += end - pos
            return end
        tail = st == _TRUNC and (pos + 8 > n or self._ts_close(pos, -1))
        return self._resync(pos, trunc_at=pos if tail else None)

    def _resync(self, pos: int, trunc_at: int | None) -> int:
        """Scan forward from ``pos`` for the next believable entry; count the bytes in between.

        A candidate is a MAVLink magic byte with a complete frame behind it whose CRC checks (or
        whose id is unknown). Because a CRC also matches random bytes once in 65536, a candidate
        must have a plausible timestamp or a good successor (an unknown id needs both).
        """
        d = self._d
        n = self._n
        st_ = self._stats
        st_.resyncs += 1
        p2 = d.find(b"\xfd", pos + 9)
        p1 = d.find(b"\xfe", pos + 9)
        while p1 >= 0 or p2 >= 0:
            if p2 < 0 or (0 <= p1 < p2):
                p = p1
                p1 = d.find(b"\xfe", p + 1)
            else:
                p = p2
                p2 = d.find(b"\xfd", p + 1)
            e = p - 8
            st, end = self._probe(e)
            if st == _TRUNC:
                if trunc_at is None and self._ts_close(e, -1):
                    trunc_at = e
                continue
            if st == _OK:
                good = self._ts_close(e, -1) or end == n or self._vouched(end, e)
            elif st == _UNKNOWN:  # no CRC: its timestamp must fit, and it must not hide a good frame
                # (with no good entry yet, only the 2000-2100 window checks the time: want a good successor)
                good = self._ts_close(e, -1) and (end == n or self._vouched(end, e) or (
                    self._last_entry >= 0 and not self._good_inside(e, end)))
            else:
                good = False
            if good:
                st_.bytes_skipped += e - pos
                return e
        if trunc_at is not None:
            st_.bytes_skipped += trunc_at - pos
            st_.truncated_tail += n - trunc_at
        else:
            st_.bytes_skipped += n - pos
        return n


def _crc_one(d: bytes, a: int, b: int, extra: int) -> int:
    """CRC-16/MCRF4XX of ``d[a:b]`` followed by the CRC_EXTRA byte."""
    if _CRC_FN is not None:
        c = _CRC_FN(d[a:b])
    else:
        c = 0xFFFF
        t = _CRC_T_LIST
        for byte in d[a:b]:
            c = (c >> 8) ^ t[(c ^ byte) & 0xFF]
    return (c >> 8) ^ _CRC_T_LIST[(c ^ extra) & 0xFF]


def _crc_batch(d: bytes, buf: np.ndarray, start: np.ndarray, end: np.ndarray,
               use_fastcrc: bool | None = None) -> np.ndarray:
    """CRC-16/MCRF4XX of ``d[start[i]:end[i]]`` for all i (int64 array, CRC_EXTRA not included)."""
    if use_fastcrc is None:
        use_fastcrc = _CRC_FN is not None
    if use_fastcrc:
        f = _CRC_FN
        return np.array([f(d[a:b]) for a, b in zip(start.tolist(), end.tolist())], dtype=np.int64)
    # numpy fallback: all frames of one length advance one byte per step
    out = np.empty(len(start), dtype=np.int64)
    lens = end - start
    for L in np.unique(lens).tolist():
        g = np.flatnonzero(lens == L)
        c = np.full(len(g), 0xFFFF, dtype=np.uint16)
        if L:
            cols = np.ascontiguousarray(sliding_window_view(buf, L)[start[g]].T)
            for j in range(L):
                c = (c >> 8) ^ _CRC_T[(c ^ cols[j]) & 0xFF]
        out[g] = c
    return out


def read_tlog(source: str | os.PathLike[str] | bytes | bytearray | memoryview,
              types: Iterable[str] | str | None = None, **kwargs: Any) -> TlogContents:
    """Index a tlog (path or bytes); see :class:`TlogReader` (``kwargs``) and :class:`TlogContents`."""
    return TlogReader(source, types=types, **kwargs).read()
