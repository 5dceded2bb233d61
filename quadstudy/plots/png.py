"""PNG files of a figure's pixels, deflated without PNG row filters.

Pillow (matplotlib's PNG writer) tries the five PNG filters on every row before deflating, half the
cost of writing a figure. Figures are mostly flat colour, which deflates well unfiltered: at level 1
the files come out about as large (an opaque figure is written as RGB, a quarter less data than
matplotlib's RGBA) in about half the time, and ISA-L's deflate (``isal``, in the ``plot`` extra) is
~10x faster again than zlib's (1 ms instead of 10 ms for a 1125 x 1539 figure), with files as small.
Format: the PNG specification (W3C, 2003), 8 bits per channel, colour type 2 (RGB) or 6 (RGBA), no
interlace, the resolution in a pHYs chunk.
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
RGB, RGBA = 2, 6  # PNG colour types


def png_bytes(rgba: np.ndarray, dpi: float, level: int) -> bytes:
    """The PNG file of the (H, W, 4) uint8 ``rgba`` pixels (rows top to bottom), ``dpi`` pixels per
    inch, deflated at ``level`` (0-3 with isal); RGB when every pixel is opaque, else RGBA."""
    height, width, _ = rgba.shape
    opaque = bool(np.all(rgba[..., 3] == 255))
    channels, colour_type = (3, RGB) if opaque else (4, RGBA)
    rows = np.zeros((height, 1 + channels * width), np.uint8)  # each row: filter type 0 (none), pixels
    rows[:, 1:] = rgba[..., :channels].reshape(height, -1)
    per_metre = round(dpi / METRES_PER_INCH)
    return b"".join(
        [
            SIGNATURE,
            _chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, colour_type, 0, 0, 0)),
            _chunk(b"pHYs", struct.pack(">IIB", per_metre, per_metre, 1)),  # unit 1: metre
            _chunk(b"IDAT", compress(rows, level)),
            _chunk(b"IEND", b""),
        ]
    )


def _chunk(kind: bytes, data: bytes) -> bytes:
    """A PNG chunk: length, type, data, CRC-32 of type and data."""
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
