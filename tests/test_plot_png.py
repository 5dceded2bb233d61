"""The figures' PNG writer: files any PNG reader decodes to the same pixels, with their resolution."""

from __future__ import annotations

import io
import zlib

import numpy as np
import pytest

PIL = pytest.importorskip("PIL.Image")

from quadstudy.plots import png  # noqa: E402


def decoded(data: bytes):
    image = PIL.open(io.BytesIO(data))
    image.load()  # checks every chunk's CRC and the deflate stream
    return image


@pytest.mark.parametrize("deflate", ["isal or zlib", "zlib"])
def test_png_bytes_decode_to_the_pixels(deflate, monkeypatch):
    if deflate == "zlib":  # the fallback without isal
        monkeypatch.setattr(png, "compress", zlib.compress)
    rng = np.random.default_rng(7)
    rgba = rng.integers(0, 256, size=(37, 53, 4), dtype=np.uint8)
    image = decoded(png.png_bytes(rgba, 150, 1))
    assert (image.mode, image.size) == ("RGBA", (53, 37))
    assert image.info["dpi"] == pytest.approx((150, 150), abs=0.02)  # stored as whole pixels per metre
    np.testing.assert_array_equal(np.asarray(image), rgba)
