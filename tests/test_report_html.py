"""quadstudy report --format html: one self-contained page, loaded in a real browser (headless Chromium).

The browser tests skip when no ``chromium`` is on PATH (Debian package ``chromium``; ``.ci/run``
installs it, so CI runs them).
"""

from __future__ import annotations

import base64
import hashlib
import re
import shutil
import struct
import subprocess
import zlib
from pathlib import Path

import pytest
from typer.testing import CliRunner

from quadstudy.cli import app

STUDY = """\
study: tiny
profile: mine
base: {duration: 1.0, reference: {kind: step, axis: z}}
matrix:
  controller: [{kind: pid, label: pid}, {kind: mpc, label: mpc}]
"""
#: Marks every image with whether it decoded, once the page has loaded (added to a copy of the page
#: only: the report itself has no script).
PROBE = (
    "<script>addEventListener('load', () => { for (const img of document.images) "
    "img.setAttribute('data-loaded', img.complete && img.naturalWidth > 0 ? 'yes' : 'no'); "
    "document.body.setAttribute('data-probed', 'yes'); });</script>"
)
BROWSER = shutil.which("chromium") or shutil.which("chromium-browser")
needs_browser = pytest.mark.skipif(
    BROWSER is None, reason="no chromium on PATH (apt-get install chromium; .ci/run installs it)"
)


@pytest.fixture(scope="module")
def page(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("html")
    (root / "tiny.yaml").write_text(STUDY)
    runner = CliRunner()
    result = runner.invoke(app, ["run", str(root / "tiny.yaml"), "--out", str(root / "results")])
    assert result.exit_code == 0, result.output
    out = root / "report.html"
    result = runner.invoke(
        app, ["report", "--results", str(root / "results"), "--format", "html", "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    return out


def test_page_is_self_contained_with_contents_tables_and_figures(page):
    text = page.read_text()
    assert not re.search(r"""(?:src|href)=["']?(?:https?:)?//""", text)  # nothing fetched
    assert "<script" not in text
    sources = re.findall(r'<img src="([^"]*)"', text)
    assert sources and all(src.startswith("data:image/png;base64,") for src in sources)
    anchors = set(re.findall(r'id="([^"]+)"', text))
    links = re.findall(r'<a href="#([^"]+)"', text)
    assert links and set(links) <= anchors
    assert "Study tiny: every case" in text and "tiny-mpc" in text and "Stability overview: tiny" in text


def test_page_figures_drawn_by_two_workers_are_the_same_page(page):
    out = page.with_name("report-jobs2.html")
    result = CliRunner().invoke(
        app,
        ["report", "--results", str(page.parent / "results"), "--format", "html", "--jobs", "2"]
        + ["--out", str(out)],
    )
    assert result.exit_code == 0, result.output
    assert _pixels_for_images(out.read_text()) == _pixels_for_images(page.read_text())


def _pixels_for_images(text: str) -> str:
    """The page with each embedded PNG replaced by a digest of its pixel rows (its IDAT inflated): the
    deflate of ISA-L (plots/png.py) may choose other, equally valid, bytes for the same pixels."""

    def rows(match: re.Match) -> str:
        data = base64.b64decode(match.group(1))
        chunks, at = [], 8
        while at < len(data):
            (length,) = struct.unpack(">I", data[at : at + 4])
            if data[at + 4 : at + 8] == b"IDAT":
                chunks.append(data[at + 8 : at + 8 + length])
            at += 12 + length
        return hashlib.sha256(zlib.decompress(b"".join(chunks))).hexdigest()

    return re.sub(r"data:image/png;base64,([A-Za-z0-9+/=]+)", rows, text)


def _chromium(*arguments: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [
            BROWSER,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--virtual-time-budget=10000",
            *arguments,
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


@needs_browser
def test_chromium_renders_every_table_and_image(page, tmp_path):
    probed = tmp_path / "probed.html"
    probed.write_text(page.read_text().replace("</body>", PROBE + "</body>"))
    done = _chromium("--enable-logging=stderr", "--dump-dom", probed.as_uri())
    assert done.returncode == 0, done.stderr[-2000:]
    dom = done.stdout
    assert 'data-probed="yes"' in dom
    images = re.findall(r"<img [^>]*>", dom)
    assert len(images) == page.read_text().count("<img ") >= 3
    assert all('data-loaded="yes"' in image for image in images), [i[-80:] for i in images if "yes" not in i]
    assert dom.count("<table") >= 2 and "<td" in dom  # the study table and the stability overview
    assert not re.search(r"Failed to load resource|net::ERR_", done.stderr)


@needs_browser
def test_chromium_screenshot_is_not_blank(page, tmp_path):
    from matplotlib.image import imread

    shot = tmp_path / "page.png"
    done = _chromium(f"--screenshot={shot}", "--window-size=1280,1600", page.as_uri())
    assert done.returncode == 0 and shot.is_file(), done.stderr[-2000:]
    pixels = imread(shot)[..., :3]
    assert pixels.shape[:2] == (1600, 1280)
    assert pixels.std() > 0.05  # text, tables and figures, not one flat colour
    assert (pixels.min(axis=2) < 0.5).mean() > 0.005  # some dark ink on the page
