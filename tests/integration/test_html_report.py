"""``fxt compare`` writes ``index.html``: one self-contained page that a browser opens from disk, with
the metrics table, every figure, the command and the versions. Rendered in headless Chromium
(Debian's ``chromium`` package; skipped where it is not installed)."""

from __future__ import annotations

import html.parser
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
CHROMIUM = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)), None)

pytestmark = [pytest.mark.slow, pytest.mark.third_party,
              pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install chromium)")]


class _Page(html.parser.HTMLParser):
    """The parts of the rendered DOM the test looks at."""

    def __init__(self) -> None:
        super().__init__()
        self.body: dict[str, str] = {}
        self.images: list[str] = []
        self.cells: list[list[str]] = []
        self.pre = ""
        self._in: list[str] = []
        self.links: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "body":
            self.body = a
        if tag == "img":
            self.images.append(a.get("src", ""))
        if tag == "tr":
            self.cells.append([])
        for k in ("href", "src"):
            if k in a and tag != "img":
                self.links.append(a[k])
        self._in.append(tag)

    def handle_endtag(self, tag):
        if self._in and self._in[-1] == tag:
            self._in.pop()

    def handle_data(self, data):
        if self._in and self._in[-1] in ("td", "th") and self.cells:
            self.cells[-1].append(data.strip())
        if self._in and self._in[-1] == "pre":
            self.pre += data


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("report") / "R"
    r = subprocess.run([sys.executable, "-m", "fxt_offboard.cli", "compare", "missions/paper_steps.toml", "--out",
                        str(out), "-q"], cwd=REPO, capture_output=True, text=True, timeout=600,
                       stdin=subprocess.DEVNULL)
    assert r.returncode == 0, r.stderr[-2000:]
    assert f"open {out / 'index.html'}" in r.stdout
    return out


def _render(page: Path, profile: Path) -> str:
    r = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                        f"--user-data-dir={profile}", "--virtual-time-budget=20000", "--dump-dom", page.as_uri()],
                       capture_output=True, text=True, timeout=180, stdin=subprocess.DEVNULL)
    assert r.returncode == 0 and "<body" in r.stdout, r.stderr[-2000:]
    return r.stdout


def test_index_html_shows_the_tables_and_every_figure(report, tmp_path):
    # Given the report folder of `fxt compare missions/paper_steps.toml --out R`
    pngs = sorted(p.name for p in report.glob("*.png"))
    assert len(pngs) >= 7  # five comparison figures and one per observer
    # When headless Chromium opens R/index.html from disk
    page = _Page()
    page.feed(_render(report / "index.html", tmp_path / "chromium"))
    # Then it decoded every image, and there is one per PNG of the folder, embedded (nothing fetched)
    assert page.body.get("data-images-decoded") == f"{len(pngs)}/{len(pngs)}", page.body
    assert len(page.images) == len(pngs) and all(s.startswith("data:image/png;base64,") for s in page.images)
    assert not [u for u in page.links if re.match(r"(https?:)?//", u)]
    # and the metrics table has its header and one row per controller, with the numbers of metrics.md
    header, *rows = [c for c in page.cells if c]
    assert header[0] == "controller" and any("RMSE 20-40s" in h for h in header)
    assert [r[0] for r in rows] == ["afxtdobc", "esobc", "ftbc", "bc"]
    md = (report / "metrics.md").read_text()
    for r in rows:
        assert r[1] in md and r[2] in md
    # and the command and versions are on the page
    assert "fxt compare missions/paper_steps.toml" in page.pre and "numpy:" in page.pre and "sha256" in page.pre
