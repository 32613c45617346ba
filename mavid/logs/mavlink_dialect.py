"""MAVLink message layouts as numpy dtypes, built from pymavlink's generated dialect modules.

Nothing here is hand-written per message: each pymavlink message class carries its wire format
(`unpacker.format`, little endian, fields in wire order = `ordered_fieldnames`, extensions
last), its `crc_extra` and its `fieldnames` (the order pymavlink reports them in). The MAVLink 2
definitions (`pymavlink.dialects.v20.<dialect>`) are used for both wire versions: a MAVLink 1
packet simply carries no extension bytes, which decode as zeros exactly as pymavlink does.
"""

from __future__ import annotations

import importlib
import re
from dataclasses import dataclass
from functools import cache
from types import ModuleType

import numpy as np

from mavid.errors import LogFormatError

# struct code -> numpy scalar type (the format string is little endian: '<' prefix)
_STRUCT_TO_NUMPY = {
    "b": "i1", "B": "u1", "h": "<i2", "H": "<u2", "i": "<i4", "I": "<u4",
    "q": "<i8", "Q": "<u8", "f": "<f4", "d": "<f8",
}
_TOKEN = re.compile(r"(\d*)([a-zA-Z])")


@dataclass(frozen=True)
class MessageSpec:
    """One message type: id, name, CRC_EXTRA, full payload length and its numpy layout.

    dtype: structured, fields in wire order, itemsize == wire_len [bytes].
    fieldnames: pymavlink's (XML) order, used for MessageTable.fields.
    char_fields: char[N] fields, decoded to str like pymavlink (cut at the first NUL, ASCII with
    U+FFFD for bytes >= 0x80).
    """

    msgid: int
    name: str
    crc_extra: int
    wire_len: int
    dtype: np.dtype
    fieldnames: tuple[str, ...]
    char_fields: frozenset[str]


@dataclass(frozen=True)
class Dialect:
    """All messages of one dialect, plus a dense CRC_EXTRA lookup table.

    crc_extra_table[msgid] is the CRC_EXTRA (0..255) or -1 for ids the dialect does not define;
    ids >= crc_extra_table.size are unknown as well.
    """

    name: str
    module: ModuleType
    specs: dict[int, MessageSpec]
    by_name: dict[str, MessageSpec]
    crc_extra_table: np.ndarray

    def spec_of(self, type_name: str) -> MessageSpec:
        try:
            return self.by_name[type_name]
        except KeyError:
            raise LogFormatError(
                f"message type {type_name!r} is not defined in the MAVLink dialect "
                f"{self.name!r}") from None

    def name_of(self, msgid: int) -> str:
        """Type name, or pymavlink's 'UNKNOWN_<id>' for ids the dialect lacks."""
        spec = self.specs.get(int(msgid))
        return spec.name if spec is not None else f"UNKNOWN_{int(msgid)}"


def _spec_from_class(cls) -> MessageSpec:
    fmt = cls.unpacker.format
    if isinstance(fmt, bytes):
        fmt = fmt.decode()
    if not fmt.startswith("<"):
        raise ValueError(f"{cls.msgname}: unexpected byte order in struct format {fmt!r}")
    tokens = _TOKEN.findall(fmt[1:])
    names = list(cls.ordered_fieldnames)
    if len(tokens) != len(names):
        raise ValueError(f"{cls.msgname}: {len(tokens)} struct fields for {len(names)} names")
    fields = []
    chars = set()
    for (count, code), name in zip(tokens, names, strict=True):
        n = int(count) if count else 1
        if code == "s" or code == "c":
            fields.append((name, f"S{n}"))
            chars.add(name)
        elif n == 1:
            fields.append((name, _STRUCT_TO_NUMPY[code]))
        else:
            fields.append((name, _STRUCT_TO_NUMPY[code], (n,)))
    dtype = np.dtype(fields)
    if dtype.itemsize != cls.unpacker.size:
        raise ValueError(f"{cls.msgname}: dtype size {dtype.itemsize} != {cls.unpacker.size}")
    return MessageSpec(
        msgid=int(cls.id), name=str(cls.msgname), crc_extra=int(cls.crc_extra),
        wire_len=int(cls.unpacker.size), dtype=dtype,
        fieldnames=tuple(cls.fieldnames), char_fields=frozenset(chars))


@cache
def load_dialect(name: str = "ardupilotmega") -> Dialect:
    """The MAVLink 2 definitions of pymavlink's dialect `name` (e.g. 'ardupilotmega', 'common').

    Raises LogFormatError when pymavlink has no such dialect.
    """
    if not re.fullmatch(r"[A-Za-z0-9_]+", name or ""):
        raise LogFormatError(f"invalid MAVLink dialect name {name!r}")
    try:
        module = importlib.import_module(f"pymavlink.dialects.v20.{name}")
    except ImportError as exc:
        raise LogFormatError(f"pymavlink has no MAVLink dialect {name!r} ({exc})") from exc
    specs = {int(k): _spec_from_class(cls) for k, cls in module.mavlink_map.items()}
    table = np.full(max(specs) + 1, -1, dtype=np.int16)
    for k, spec in specs.items():
        table[k] = spec.crc_extra
    return Dialect(name=name, module=module, specs=specs,
                   by_name={s.name: s for s in specs.values()}, crc_extra_table=table)


def decode_chars(raw: np.ndarray) -> np.ndarray:
    """S<n> column -> str array, as pymavlink decodes char[N]: up to the first NUL, ASCII,
    bytes >= 0x80 replaced by U+FFFD."""
    out = [b.split(b"\0", 1)[0].decode("ascii", errors="replace") for b in raw.tolist()]
    return np.array(out, dtype=str) if out else np.zeros(0, dtype="<U1")
