"""PNG files of a figure's pixels, deflated without PNG row filters.

Pillow (matplotlib's PNG writer) tries the five PNG filters on every row before deflating, most of
the cost of writing a figure. Figures are mostly flat colour, which deflates well unfiltered, and
ISA-L's deflate (``isal``, in the ``plot`` extra) at level 1 is ~10x faster than zlib's: ~2 ms for a
1125 x 1539 figure (copying the rows 0.5, deflating 1.5) instead of 25-55 ms, with files as small.
The pixels stay RGBA as drawn: dropping the alpha channel (a strided copy) cost more than deflating.
Format: the PNG specification (W3C, 2003), 8-bit RGBA (colour type 6), no interlace, the resolution
in a pHYs chunk.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

try:
    from isal.isal_zlib import compress
except ImportError:  # matplotlib installed without the plot extra: zlib's own, slower
    from zlib import compress

SIGNATURE = b"\x89PNG\r\n\x1a\n"
METRES_PER_INCH = 0.0254
RGBA = 6  # PNG colour type


def png_bytes(rgba: np.ndarray, dpi: float, level: int) -> bytes:
    """The PNG file of the (H, W, 4) uint8 ``rgba`` pixels (rows top to bottom), ``dpi`` pixels per
    inch, deflated at ``level`` (0-3 with isal)."""
    height, width, _ = rgba.shape
    rows = np.empty((height, 1 + 4 * width), np.uint8)
    rows[:, 0] = 0  # each row: its filter type (0, none), then its pixels
    rows[:, 1:] = rgba.reshape(height, -1)
    per_metre = round(dpi / METRES_PER_INCH)
    return b"".join(
        [
            SIGNATURE,
            _chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, RGBA, 0, 0, 0)),
            _chunk(b"pHYs", struct.pack(">IIB", per_metre, per_metre, 1)),  # unit 1: metre
            _chunk(b"IDAT", compress(rows, level)),
            _chunk(b"IEND", b""),
        ]
    )


def _chunk(kind: bytes, data: bytes) -> bytes:
    """A PNG chunk: length, type, data, CRC-32 of type and data."""
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
