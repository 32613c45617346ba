"""Fast, CRC-checked reader of MAVLink telemetry logs (.tlog), decoding into numpy arrays.

A .tlog is a sequence of records: an 8-byte big-endian timestamp (µs since the Unix epoch, the
time the ground station received the packet) followed by one MAVLink 1 (0xFE) or MAVLink 2
(0xFD) packet. pymavlink's reader turns every packet into a Python object (~50 k msgs/s); here
the whole file is handled with array operations instead:

1. Frame scan: every byte position whose byte +8 is a start marker is a candidate record. Its
   length follows from the len byte (and, for MAVLink 2, the signed flag: 13 signature bytes
   after the CRC). A candidate whose end is followed by another candidate (or the end of file)
   is *linked*; nearly every real record is, and only ~5 % of the spurious candidates inside
   payloads are.
2. CRC: the X.25 (CRC-16/MCRF4XX) checksum of all linked candidates with a known id is computed
   at once, two bytes per step with a 64 Ki-entry table, across all packets simultaneously
   (sorted by length so that each step works on a prefix), seeded with the message's
   CRC_EXTRA at the end. Valid = known id, supported incompat flags, CRC matches.
3. Gaps: wherever the valid records do not tile the file (corruption, unknown ids, a record
   whose successor is damaged), every remaining candidate inside the gap is CRC-checked too, so
   an intact record is found even when both neighbours are damaged.
4. Decode: payloads of each requested type are gathered into an (n, wire_len) byte matrix,
   zero-padded where MAVLink 2 truncated trailing zeros (and for MAVLink 1 packets without the
   extension fields), and viewed with a structured dtype built from pymavlink's format string.

`read_tlog_reference` is pymavlink's own recv_match loop returning the same structure; the tests
assert both give identical values. Field layouts and CRC_EXTRA come from pymavlink's dialect
modules (see mavid.logs.mavlink_dialect).
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mavid.errors import LogFormatError
from mavid.logs.flightlog import MessageTable, ParseStats
from mavid.logs.mavlink_dialect import Dialect, MessageSpec, decode_chars, load_dialect

STX_V1 = 0xFE
STX_V2 = 0xFD
IFLAG_SIGNED = 0x01
SIGNATURE_LEN = 13
TS_LEN = 8  # tlog record timestamp
# zero bytes appended to the file buffer so that every gather past a candidate's end (next
# marker, CRC, payload window) stays in bounds: 8 + 10 + 255 + 2 + 13 + 8 + margin
_PAD = 320
_MAX_CHAIN = 10_000  # longest run of CRC-failed / unknown-id records followed record by record
_SCAN_CHUNK = 1 << 24  # bytes per marker-scan step (bounds the temporaries)
_CRC_CHUNK = 16384  # packets per CRC run (keeps a run's bytes in the CPU cache)


# -- CRC-16/MCRF4XX (X.25) tables ------------------------------------------------------------
def _crc_tables() -> tuple[np.ndarray, np.ndarray]:
    t1 = np.zeros(256, dtype=np.uint16)
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ 0x8408 if c & 1 else c >> 1
        t1[i] = c
    # Two bytes at once: with x = crc ^ (b0 | b1 << 8) the reflected byte step applied twice is
    # a function of x alone: t2[x] = (t1[x & 255] >> 8) ^ t1[((x >> 8) ^ t1[x & 255]) & 255].
    x = np.arange(65536, dtype=np.uint32)
    a = t1[x & 0xFF].astype(np.uint32)
    t2 = ((a >> 8) ^ t1[((x >> 8) ^ a) & 0xFF]).astype(np.uint16)
    return t1, t2


_T1, _T2 = _crc_tables()


def crc16_mcrf4xx(data: bytes, crc: int = 0xFFFF) -> int:
    """Byte-wise reference of the table CRC (used by the tests and `is_tlog`)."""
    for b in data:
        crc = (crc >> 8) ^ int(_T1[(crc ^ b) & 0xFF])
    return crc


# -- public containers ------------------------------------------------------------------------
@dataclass
class TlogData:
    """Result of reading a tlog.

    messages: decoded types, name -> MessageTable (t_log = record timestamp, s since epoch).
    stats: what was skipped. counts: every message type seen with a valid CRC (also the ones not
    decoded), plus 'UNKNOWN_<id>' for framed packets whose id the dialect does not define.
    offsets: per decoded type, the byte offset of each message's record (its timestamp) in the
    file, to locate a message in a hex dump.
    """

    path: str
    messages: dict[str, MessageTable]
    stats: ParseStats
    counts: dict[str, int] = field(default_factory=dict)
    offsets: dict[str, np.ndarray] = field(default_factory=dict)


# -- frame scan -------------------------------------------------------------------------------
@dataclass
class _Frames:
    """All candidate records (one per byte position whose byte + 8 is a start marker)."""

    s: np.ndarray  # record start (timestamp) [byte offset], sorted
    e: np.ndarray  # record end (exclusive)
    v2: np.ndarray  # bool
    plen: np.ndarray  # payload length (len byte)
    msgid: np.ndarray  # int64
    flags_ok: np.ndarray  # v1, or v2 with no incompat flag other than SIGNED
    known: np.ndarray  # id defined in the dialect
    complete: np.ndarray  # e <= file size


def _scan(dp: np.ndarray, n: int, dialect: Dialect) -> _Frames:
    # marker test (b + 3) mod 256 < 2 <=> b in {0xFD, 0xFE}, in chunks to bound temporaries
    chunk = _SCAN_CHUNK
    parts = []
    tmp = np.empty(min(chunk, max(n - TS_LEN, 0)), dtype=np.uint8)
    for a in range(TS_LEN, n, chunk):
        m = dp[a:min(a + chunk, n)]
        t = tmp[:m.size]
        np.add(m, np.uint8(3), out=t)
        parts.append(np.flatnonzero(t < 2) + (a - TS_LEN))
    s = np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
    v2 = dp[s + 8] == STX_V2
    plen = dp[s + 9].astype(np.int64)
    inc = dp[s + 10]
    signed = v2 & ((inc & IFLAG_SIGNED) != 0)
    # v1: 6 header + payload + 2 CRC; v2: 10 header + payload + 2 CRC (+ 13 signature)
    e = s + TS_LEN + plen + np.where(v2, 12, 8) + np.where(signed, SIGNATURE_LEN, 0)
    v2id = (dp[s + 15].astype(np.int64) | (dp[s + 16].astype(np.int64) << 8)
            | (dp[s + 17].astype(np.int64) << 16))
    msgid = np.where(v2, v2id, dp[s + 13].astype(np.int64))
    table = dialect.crc_extra_table
    known = msgid < table.size
    known[known] = table[msgid[known]] >= 0
    flags_ok = ~v2 | ((inc & ~np.uint8(IFLAG_SIGNED)) == 0)
    return _Frames(s=s, e=e, v2=v2, plen=plen, msgid=msgid, flags_ok=flags_ok, known=known,
                   complete=e <= n)


def _is_marker(b: np.ndarray) -> np.ndarray:
    return (b >= STX_V2) & (b <= STX_V1)


def _crc_valid(buf: bytearray, dp: np.ndarray, fr: _Frames, idx: np.ndarray,
               dialect: Dialect) -> np.ndarray:
    """CRC check of candidates `idx` (sorted, all complete, known id): bool per entry of idx.

    Done in runs of consecutive packets so that the bytes one run reads stay in the CPU cache
    over all its byte-pair steps (1.4x faster than one pass on a 14 MB log)."""
    chunk = _CRC_CHUNK
    if idx.size <= chunk:
        return _crc_valid_run(buf, dp, fr, idx, dialect)
    return np.concatenate([_crc_valid_run(buf, dp, fr, idx[a:a + chunk], dialect)
                           for a in range(0, idx.size, chunk)])


def _crc_valid_run(buf: bytearray, dp: np.ndarray, fr: _Frames, idx: np.ndarray,
                   dialect: Dialect) -> np.ndarray:
    n = idx.size
    if n == 0:
        return np.zeros(0, dtype=bool)
    s = fr.s[idx]
    ncov = fr.plen[idx] + np.where(fr.v2[idx], 9, 5)  # header after STX + payload
    order = np.argsort((-ncov).astype(np.int16), kind="stable")  # radix sort
    nc = ncov[order]
    pos = s[order] + 9  # first byte after STX
    extra = dialect.crc_extra_table[fr.msgid[idx][order]].astype(np.uint16)
    stored = dp[pos + nc].astype(np.uint16) | (dp[pos + nc + 1].astype(np.uint16) << 8)
    w16 = np.ndarray((len(buf) - 1,), dtype="<u2", buffer=buf, strides=(1,))
    npairs = nc >> 1
    kmax = int(npairs[0])
    # active[k] = number of packets with more than k byte pairs: a prefix, as nc is descending
    active = np.searchsorted(-npairs, -np.arange(kmax), side="left")
    crc = np.full(n, 0xFFFF, dtype=np.uint16)
    for k in range(kmax):
        a = int(active[k])
        c = crc[:a]
        p = pos[:a]
        np.bitwise_xor(c, w16[p], out=c)
        np.take(_T2, c, out=c, mode="clip")
        p += 2
    odd = (nc & 1) == 1
    # last data byte (odd length) and CRC_EXTRA as one more pair; else CRC_EXTRA alone
    w = dp[pos].astype(np.uint16) | (extra << 8)
    crc_odd = _T2[crc ^ w]
    crc_even = _T1[(crc ^ extra) & 0xFF] ^ (crc >> 8)
    crc = np.where(odd, crc_odd, crc_even)
    ok = np.empty(n, dtype=bool)
    ok[order] = crc == stored
    return ok


def _drop_overlaps(s: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Keep-mask over packets [s, e) sorted by start so that no two packets overlap.

    Only the packets must not overlap: in a spliced file a record's timestamp may cover the end
    of the previous packet. Overlaps arise when a spurious candidate inside a payload passes the
    16-bit CRC (about 1 in 65536 of them). Within each cluster of mutually overlapping packets,
    those whose record starts where another one ends win, then the earlier one.
    """
    keep = np.ones(s.size, dtype=bool)
    if s.size < 2:
        return keep
    prev_end = np.maximum.accumulate(e)
    starts_cluster = np.r_[True, s[1:] >= prev_end[:-1]]
    bad_clusters = np.flatnonzero(~starts_cluster)
    if bad_clusters.size == 0:
        return keep
    cluster_id = np.cumsum(starts_cluster) - 1
    ends = set(e.tolist())
    for cid in np.unique(cluster_id[bad_clusters]).tolist():
        members = np.flatnonzero(cluster_id == cid).tolist()
        members.sort(key=lambda i: (int(s[i]) - TS_LEN not in ends, int(s[i])))
        taken: list[tuple[int, int]] = []
        for i in members:
            a, b = int(s[i]), int(e[i])
            if all(b <= x or a >= y for x, y in taken):
                taken.append((a, b))
            else:
                keep[i] = False
    return keep


@dataclass
class _Parsed:
    valid: np.ndarray  # candidate indices of valid records, sorted by position
    bad: np.ndarray  # framed records with a known id but bad CRC / flags
    unknown: np.ndarray  # framed records with an id the dialect lacks
    truncated: int  # bytes of an incomplete last record (0 if none)
    skipped: int  # bytes not covered by any framed record (excluding the truncated tail)


def _parse(buf: bytearray, dp: np.ndarray, n: int, fr: _Frames, dialect: Dialect) -> _Parsed:
    checkable = fr.complete & fr.known & fr.flags_ok
    # linked: the next record's marker follows this one's end, or this one ends the file
    nxt = np.minimum(fr.e + TS_LEN, n + _PAD - 1)
    linked = (fr.e == n) | (fr.complete & (fr.e + TS_LEN < n) & _is_marker(dp[nxt]))
    first = np.flatnonzero(checkable & linked)
    ok1 = _crc_valid(buf, dp, fr, first, dialect)
    valid = first[ok1]
    valid = valid[_drop_overlaps(fr.s[valid] + TS_LEN, fr.e[valid])]
    checked = np.zeros(fr.s.size, dtype=bool)
    checked[first] = True

    # candidates inside the gaps between valid records
    rest = np.flatnonzero(checkable & ~checked)
    if rest.size:
        # packet extents: a record's timestamp may overlap the previous packet (spliced logs)
        vs, ve = fr.s[valid] + TS_LEN, fr.e[valid]
        sr = fr.s[rest] + TS_LEN
        if vs.size:
            j = np.searchsorted(vs, sr, side="right") - 1
            left_ok = (j < 0) | (sr >= ve[np.maximum(j, 0)])
            right = np.where(j + 1 < vs.size, vs[np.minimum(j + 1, vs.size - 1)], n)
        else:
            left_ok = np.ones(rest.size, dtype=bool)
            right = np.full(rest.size, n)
        in_gap = left_ok & (fr.e[rest] <= right)
        gap = rest[in_gap]
        ok2 = _crc_valid(buf, dp, fr, gap, dialect)
        found = gap[ok2]
        if found.size:
            found = found[_drop_overlaps(fr.s[found] + TS_LEN, fr.e[found])]
            valid = np.sort(np.concatenate([valid, found]))

    if valid.size == 0:
        return _Parsed(valid=valid, bad=valid, unknown=valid, truncated=0, skipped=n)
    # framed but not valid: records that start where a framed record ends (or at offset 0)
    is_valid = np.zeros(fr.s.size, dtype=bool)
    is_valid[valid] = True
    framed = is_valid.copy()
    frontier = np.r_[0, fr.e[valid]]
    for _ in range(_MAX_CHAIN):  # runs of invalid records are short in practice
        if frontier.size == 0:
            break
        j = np.searchsorted(fr.s, frontier)
        inb = j < fr.s.size
        j, f = j[inb], frontier[inb]
        hit = j[(fr.s[j] == f) & ~framed[j]]
        if hit.size == 0:
            break
        framed[hit] = True
        frontier = fr.e[hit[fr.complete[hit]]]
    others = np.flatnonzero(framed & ~is_valid)
    incomplete = others[~fr.complete[others]]
    others = others[fr.complete[others]]
    # ... and that end where another framed record starts (or at the end of the file): junk
    # after a valid record that merely looks like a header is skipped, not counted as a packet
    while others.size:
        starts = np.r_[fr.s[valid], fr.s[others], n]
        starts.sort()
        j = np.minimum(np.searchsorted(starts, fr.e[others]), starts.size - 1)
        keep = starts[j] == fr.e[others]
        if keep.all():
            break
        framed[others[~keep]] = False
        others = others[keep]
    unknown = others[~fr.known[others]]
    bad = others[fr.known[others]]

    # bytes covered by framed complete records (union of intervals, clipped to the file)
    cov_idx = np.flatnonzero(framed & fr.complete)
    cs, ce = fr.s[cov_idx], fr.e[cov_idx]
    covered = 0
    cov_end = 0
    if cs.size:
        prev = np.r_[0, np.maximum.accumulate(ce)[:-1]]
        covered = int(np.maximum(0, ce - np.maximum(cs, prev)).sum())
        cov_end = int(ce.max())
    truncated = 0
    tail = n - cov_end
    if incomplete.size and int(fr.s[incomplete].min()) >= cov_end:
        truncated = n - int(fr.s[incomplete].min())
    elif 0 < tail < TS_LEN + 8 and cs.size:
        truncated = tail  # cut inside the timestamp or header of the last record
    skipped = n - covered - truncated
    return _Parsed(valid=valid, bad=bad, unknown=unknown, truncated=truncated, skipped=skipped)


# -- decoding ---------------------------------------------------------------------------------
def _decode(spec: MessageSpec, dp: np.ndarray, fr: _Frames, rows: np.ndarray,
            t_log: np.ndarray) -> MessageTable:
    """Payloads of candidate `rows` (all of type spec) -> MessageTable."""
    s = fr.s[rows]
    v2 = fr.v2[rows]
    width = spec.wire_len
    ps = s + np.where(v2, 18, 14)  # payload start
    if rows.size and width:
        win = np.lib.stride_tricks.sliding_window_view(dp, width)
        mat = win[ps]  # (n, width) copy
        plen = fr.plen[rows]
        if (plen < width).any():  # MAVLink 2 zero truncation / MAVLink 1 without extensions
            mat *= np.arange(width)[None, :] < plen[:, None]
    else:
        mat = np.zeros((rows.size, width), dtype=np.uint8)
    rec = mat.view(spec.dtype).reshape(rows.size)
    fields: dict[str, np.ndarray] = {}
    for name in spec.fieldnames:
        col = rec[name]
        fields[name] = decode_chars(col) if name in spec.char_fields else col.copy()
    srcsys = dp[s + np.where(v2, 13, 11)]
    srccomp = dp[s + np.where(v2, 14, 12)]
    return MessageTable(spec.name, t_log, fields, srcsys, srccomp)


def _tusec(buf: bytearray, s: np.ndarray) -> np.ndarray:
    """Record timestamps [µs since epoch] at offsets s (big-endian uint64)."""
    view = np.ndarray((len(buf) - 7,), dtype=">u8", buffer=buf, strides=(1,))
    return view[s]


def _read_bytes(path: Path) -> tuple[bytearray, int]:
    try:
        with open(path, "rb") as fh:
            n = os.fstat(fh.fileno()).st_size
            buf = bytearray(n + _PAD)
            got = fh.readinto(memoryview(buf)[:n])
    except OSError as exc:
        raise LogFormatError(f"{path}: cannot read the telemetry log ({exc.strerror})") from exc
    return buf, int(got)


class _NoBar:
    def __enter__(self) -> _NoBar:
        return self

    def __exit__(self, *exc) -> None:
        return None

    def update(self, n: int = 1) -> None:
        return None


class _Bar:
    """A rich progress bar on stderr over the parse stages (rich is a declared dependency)."""

    def __init__(self, total: int, desc: str) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

        self._p = Progress(TextColumn("{task.description}"), BarColumn(),
                           MofNCompleteColumn(), TextColumn("steps"),
                           console=Console(stderr=True), transient=True)
        self._task = self._p.add_task(desc, total=total)

    def __enter__(self) -> _Bar:
        self._p.start()
        self._p.console.print(f"reading {self._p.tasks[0].description}", highlight=False)
        return self

    def __exit__(self, *exc) -> None:
        self._p.stop()

    def update(self, n: int = 1) -> None:
        self._p.advance(self._task, n)


def _progress(progress: bool, total: int, desc: str):
    return _Bar(total, desc) if progress else _NoBar()


def read_tlog(path: str | Path, types: Iterable[str] | None = None,
              dialect: str = "ardupilotmega", progress: bool = False) -> TlogData:
    """Read a .tlog; decode the message types `types` (all types present when None).

    Only messages with a valid CRC (with the dialect's CRC_EXTRA) are returned; corrupt bytes,
    CRC failures, unknown ids and a truncated last record are skipped and reported in .stats.
    Raises LogFormatError when the file is empty, unreadable or holds no valid MAVLink packet.
    """
    path = Path(path)
    dia = load_dialect(dialect)
    if isinstance(types, str):
        types = [types]
    wanted = None if types is None else list(dict.fromkeys(types))
    specs = None if wanted is None else [dia.spec_of(t) for t in wanted]
    buf, n = _read_bytes(path)
    if n == 0:
        raise LogFormatError(f"{path}: the file is empty")
    with _progress(progress, 4, path.name) as bar:
        dp = np.frombuffer(buf, dtype=np.uint8)
        fr = _scan(dp, n, dia)
        bar.update()
        parsed = _parse(buf, dp, n, fr, dia)
        bar.update()
        valid = parsed.valid
        if valid.size == 0:
            raise LogFormatError(
                f"{path}: not a MAVLink telemetry log: no packet with a valid CRC in {n} bytes "
                f"({_describe_head(buf[:16])})")
        ids = fr.msgid[valid]
        order = np.argsort(ids, kind="stable")  # keeps file order within a type
        sorted_ids = ids[order]
        uids, first, cnt = np.unique(sorted_ids, return_index=True, return_counts=True)
        counts = {dia.specs[int(u)].name: int(c) for u, c in zip(uids, cnt, strict=True)}
        if parsed.unknown.size:
            uu, uc = np.unique(fr.msgid[parsed.unknown], return_counts=True)
            counts.update({f"UNKNOWN_{int(u)}": int(c) for u, c in zip(uu, uc, strict=True)})
        if specs is None:
            specs = [dia.specs[int(u)] for u in uids]
        bar.update()
        t_all = _tusec(buf, fr.s[valid]).astype(np.float64) * 1.0e-6
        messages: dict[str, MessageTable] = {}
        offsets: dict[str, np.ndarray] = {}
        slot = {int(u): (int(f), int(c)) for u, f, c in zip(uids, first, cnt, strict=True)}
        for spec in specs:
            f0, c = slot.get(spec.msgid, (0, 0))
            sel = order[f0:f0 + c]
            messages[spec.name] = _decode(spec, dp, fr, valid[sel], t_all[sel])
            offsets[spec.name] = fr.s[valid[sel]]
        bar.update()
    stats = _stats(parsed, fr, dia, n)
    return TlogData(str(path), messages, stats, counts, offsets)


def _describe_head(head: bytes) -> str:
    return f"first bytes {bytes(head).hex(' ')}" if head else "no bytes"


def _stats(parsed: _Parsed, fr: _Frames, dia: Dialect, n: int) -> ParseStats:
    st = ParseStats(n_messages=int(parsed.valid.size), n_bad_crc=int(parsed.bad.size),
                    n_skipped_bytes=int(parsed.skipped), n_unknown_id=int(parsed.unknown.size),
                    truncated_tail=parsed.truncated > 0)
    if parsed.bad.size:
        names = Counter(dia.name_of(i) for i in fr.msgid[parsed.bad].tolist())
        top = ", ".join(f"{k} {v}" for k, v in names.most_common(5))
        st.notes.append(f"{parsed.bad.size} packets failed the CRC check (or carry unsupported "
                        f"MAVLink 2 incompat flags) and were skipped ({top})")
    if parsed.unknown.size:
        ids = Counter(fr.msgid[parsed.unknown].tolist())
        top = ", ".join(f"id {k}: {v}" for k, v in ids.most_common(5))
        st.notes.append(f"{parsed.unknown.size} packets with ids not in the "
                        f"{dia.name} dialect were skipped ({top})")
    if parsed.skipped:
        st.notes.append(f"{parsed.skipped} of {n} bytes were not part of any MAVLink record")
    if parsed.truncated:
        st.notes.append(f"the last record is truncated ({parsed.truncated} bytes ignored)")
    return st


# -- content sniffing -------------------------------------------------------------------------
def is_tlog(first_bytes: bytes | bytearray | memoryview | str | Path) -> bool:
    """True when the bytes (or the first 4 KiB of the file at that path) look like a tlog: a
    start marker after an 8-byte timestamp and at least one packet with a valid CRC among the
    back-to-back records that fit."""
    if isinstance(first_bytes, str | Path):
        try:
            with open(first_bytes, "rb") as fh:
                b = fh.read(4096)
        except OSError:
            return False
    else:
        b = bytes(first_bytes)
    dia = load_dialect("ardupilotmega")
    pos, good = 0, 0
    while pos + TS_LEN + 3 <= len(b) and good < 2:
        stx = b[pos + TS_LEN]
        if stx not in (STX_V1, STX_V2):
            return False
        plen = b[pos + TS_LEN + 1]
        hdr = 10 if stx == STX_V2 else 6
        sig = SIGNATURE_LEN if stx == STX_V2 and b[pos + TS_LEN + 2] & IFLAG_SIGNED else 0
        end = pos + TS_LEN + hdr + plen + 2 + sig
        if end > len(b):
            break
        pkt = b[pos + TS_LEN:end]
        msgid = pkt[5] if stx == STX_V1 else pkt[7] | pkt[8] << 8 | pkt[9] << 16
        spec = dia.specs.get(msgid)
        if spec is not None:
            crc = crc16_mcrf4xx(bytes(pkt[1:hdr + plen]) + bytes([spec.crc_extra]))
            good += crc == (pkt[hdr + plen] | pkt[hdr + plen + 1] << 8)
        pos = end
    return good >= 1


# -- pymavlink reference path -----------------------------------------------------------------
def open_with_pymavlink(path: str | Path, dialect: str = "ardupilotmega"):
    """pymavlink's reader of a tlog (mavutil.mavlogfile; recv_match() gives its messages with
    _timestamp = the record's time [s]) with the MAVLink 2 definitions (see below)."""
    from pymavlink import mavutil

    old_env = os.environ.get("MAVLINK20")
    old_dialect = (mavutil.mavlink, mavutil.current_dialect)
    os.environ["MAVLINK20"] = "1"
    try:
        return mavutil.mavlink_connection(str(path), dialect=dialect)
    except OSError as exc:
        raise LogFormatError(f"{path}: cannot read the telemetry log ({exc.strerror})") from exc
    finally:
        # the connection keeps its own parser; leave pymavlink's globals as they were
        mavutil.mavlink, mavutil.current_dialect = old_dialect
        if old_env is None:
            os.environ.pop("MAVLINK20", None)
        else:
            os.environ["MAVLINK20"] = old_env


def read_tlog_reference(path: str | Path, types: Iterable[str] | None = None,
                        dialect: str = "ardupilotmega") -> TlogData:
    """The same result built with pymavlink's mavlink_connection + recv_match loop.

    pymavlink picks the MAVLink 1.0 definitions (no extension fields, fewer messages) when the
    first packet of a log is MAVLink 1 unless MAVLINK20 is set, so it is set while opening: both
    paths then use the MAVLink 2 definitions. BAD_DATA (CRC failures, bad prefixes) is counted,
    never returned.
    """
    path = Path(path)
    dia = load_dialect(dialect)
    if isinstance(types, str):
        types = [types]
    wanted = None if types is None else set(types)
    if wanted is not None:
        for t in wanted:
            dia.spec_of(t)
    conn = open_with_pymavlink(path, dialect)
    rows: dict[str, list] = {}
    counts: Counter[str] = Counter()
    st = ParseStats()
    try:
        while True:
            m = conn.recv_match()
            if m is None:
                break
            name = m.get_type()
            if name == "BAD_DATA":
                if "CRC" in m.reason or "incompat" in m.reason:
                    st.n_bad_crc += 1
                else:
                    st.n_skipped_bytes += len(m.data)
                continue
            counts[name] += 1
            if name.startswith("UNKNOWN_"):
                st.n_unknown_id += 1
                continue
            st.n_messages += 1
            if wanted is None or name in wanted:
                rows.setdefault(name, []).append(m)
    finally:
        conn.close()
    messages: dict[str, MessageTable] = {}
    names = list(rows) if wanted is None else list(dict.fromkeys(types))
    for name in names:
        messages[name] = _table_from_pymavlink(dia.spec_of(name), rows.get(name, []))
    if not st.n_messages:
        raise LogFormatError(f"{path}: pymavlink found no valid MAVLink message")
    return TlogData(str(path), messages, st, dict(counts))


def _table_from_pymavlink(spec: MessageSpec, msgs: list) -> MessageTable:
    t = np.array([m._timestamp for m in msgs], dtype=np.float64)
    fields: dict[str, np.ndarray] = {}
    for name in spec.fieldnames:
        vals = [getattr(m, name) for m in msgs]
        if name in spec.char_fields:
            fields[name] = np.array(vals, dtype=str) if vals else np.zeros(0, dtype="<U1")
        else:
            base = spec.dtype[name]
            dt, shape = (base.subdtype if base.subdtype else (base, ()))
            fields[name] = np.array(vals, dtype=dt).reshape((len(msgs), *shape))
    srcsys = np.array([m.get_srcSystem() for m in msgs], dtype=np.uint8)
    srccomp = np.array([m.get_srcComponent() for m in msgs], dtype=np.uint8)
    return MessageTable(spec.name, t, fields, srcsys, srccomp)
