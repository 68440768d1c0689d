"""A minimal PX4 ULog writer for tests (format version 1), written from the ULog file-format description.

Messages: header, flag bits (``B``), info (``I``), parameters (``P``), formats (``F``), subscriptions
(``A``) and data (``D``). pyulog reading these files is a real check of the reader.
"""
from __future__ import annotations

import struct

_TYPES = {"uint64_t": "Q", "uint32_t": "I", "int32_t": "i", "float": "f", "bool": "?", "double": "d",
          "uint8_t": "B", "int8_t": "b", "uint16_t": "H", "int16_t": "h"}


def write_ulog(path, topics, params=None, info=None):
    """A minimal ULog: header, flag bits, info, parameters, formats, subscriptions, data.

    ``topics``: list of ``(name, multi_id, [(type, field)], rows)`` with rows starting with the timestamp;
    ``info``: ``{key: str}`` written as ``char[n]`` info messages (for example ``sys_uuid``).
    """
    out = bytearray(b"ULog\x01\x12\x35" + bytes([1]) + struct.pack("<Q", 0))

    def msg(kind, payload):
        out.extend(struct.pack("<HB", len(payload), ord(kind)) + payload)

    msg("B", bytes(16) + struct.pack("<3Q", 0, 0, 0))
    for k, v in (info or {}).items():
        key = f"char[{len(v)}] {k}".encode()
        msg("I", bytes([len(key)]) + key + v.encode())
    for k, v in (params or {}).items():
        key = (("int32_t " if isinstance(v, int) else "float ") + k).encode()
        msg("P", bytes([len(key)]) + key + struct.pack("<i" if isinstance(v, int) else "<f", v))
    seen = set()
    for name, _, fields, _ in topics:
        if name not in seen:
            msg("F", (name + ":" + "".join(f"{t} {f};" for t, f in fields)).encode())
            seen.add(name)
    events = []
    for i, (name, mid, fields, rows) in enumerate(topics):
        msg("A", struct.pack("<BH", mid, i) + name.encode())
        code = "<" + "".join(_TYPES[t] for t, _ in fields)
        events += [(r[0], i, struct.pack(code, *r)) for r in rows]
    for _, i, payload in sorted(events, key=lambda e: (e[0], e[1])):
        msg("D", struct.pack("<H", i) + payload)
    path.write_bytes(bytes(out))
    return str(path)
