"""The ASCII header of a Prophesee RAW file: ``% key value`` lines, optionally closed by ``% end``.

Binary words start at the first line that does not begin with ``% `` (a ``%`` followed by a space):
a data byte 0x25 ('%') that is not followed by a space is data. Geometry precedence: the caller's
width and height, then the options after ``format`` (``EVT3;height=720;width=1280``), then
``geometry WxH``, then 1280 x 720 (an EVK4's sensor, what old files with only ``evt 3.0`` hold).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from stella_bench.errors import DataFileError
from stella_bench.formats._common import header_size

__all__ = ["DEFAULT_GEOMETRY", "RawHeader", "read_raw_header"]

DEFAULT_GEOMETRY = (1280, 720)
_MAX_HEADER_BYTES = 1 << 20  # a header longer than this is not a header


@dataclass(frozen=True)
class RawHeader:
    """What a RAW header says.

    Attributes
    ----------
    fields : dict of str to str
        Every ``% key value`` line (the last one wins for a repeated key).
    data_offset : int
        Byte offset of the first binary word.
    evt : str or None
        '2.0', '2.1' or '3.0' (from ``evt`` or the ``format`` name), None when the header says neither.
    width, height : int
        Sensor size in px, by the precedence above.
    endianness : str
        EVT 2.1 byte order: 'legacy' (default) or 'little'.
    """

    fields: dict[str, str] = field(default_factory=dict)
    data_offset: int = 0
    evt: str | None = None
    width: int = DEFAULT_GEOMETRY[0]
    height: int = DEFAULT_GEOMETRY[1]
    endianness: str = "legacy"


def _format_options(value: str) -> tuple[str, dict[str, str]]:
    name, *options = value.split(";")
    parsed = {}
    for option in options:
        key, sep, val = option.partition("=")
        if sep:
            parsed[key.strip().lower()] = val.strip()
    return name.strip().upper(), parsed


def _evt_version(fields: dict[str, str], format_name: str) -> str | None:
    if "evt" in fields:
        return fields["evt"].strip()
    return {"EVT3": "3.0", "EVT2": "2.0", "EVT21": "2.1"}.get(format_name)


def read_raw_header(path: str | Path, width: int | None = None, height: int | None = None) -> RawHeader:
    """Parse the header of the RAW file at ``path``; ``width``/``height`` override what it says."""
    path = Path(path)
    fields: dict[str, str] = {}
    offset = 0
    with open(path, "rb") as f:
        while offset < _MAX_HEADER_BYTES:
            start = f.read(2)
            if start != b"% ":
                break
            line = f.readline()
            offset += 2 + len(line)
            text = line.decode("ascii", errors="replace").rstrip("\r\n")
            key, _, value = text.partition(" ")
            if key == "end":
                break
            if key:
                fields[key] = value.strip()
        else:
            raise DataFileError(path, "has no end to its '%' header in its first MiB: not a RAW file")
    format_name, options = _format_options(fields.get("format", ""))
    evt = _evt_version(fields, format_name)
    geometry = (None, None)
    if "width" in options and "height" in options:
        geometry = (
            header_size(path, "format width", options["width"]),
            header_size(path, "format height", options["height"]),
        )
    elif "geometry" in fields:
        w, sep, h = fields["geometry"].lower().partition("x")
        if not sep:
            raise DataFileError(path, f"header field geometry = {fields['geometry']!r} is not WIDTHxHEIGHT")
        geometry = (header_size(path, "geometry width", w), header_size(path, "geometry height", h))
    if geometry[0] is None:
        geometry = DEFAULT_GEOMETRY
    endianness = options.get("endianness", "legacy").lower()
    return RawHeader(
        fields=fields,
        data_offset=offset,
        evt=evt,
        width=int(width) if width is not None else geometry[0],
        height=int(height) if height is not None else geometry[1],
        endianness=endianness if endianness in ("legacy", "little") else "legacy",
    )


def raw_header_text(evt: str, width: int, height: int, extra: dict[str, str] | None = None) -> bytes:
    """A header for a RAW file we write: ``evt``, ``format`` and ``geometry``, closed by ``% end``."""
    name = {"3.0": "EVT3", "2.0": "EVT2", "2.1": "EVT21"}[evt]
    lines = [
        f"% evt {evt}",
        f"% format {name};height={height};width={width}",
        f"% geometry {width}x{height}",
        *(f"% {k} {v}" for k, v in (extra or {}).items()),
        "% end",
    ]
    return ("\n".join(lines) + "\n").encode("ascii")
