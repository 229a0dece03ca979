"""Make docs/screenshots/11-designer.png: the expression designer with a face set on the domain control map.

    python docs/designer_screen.py [-o docs/screenshots/11-designer.png] [--window 1400x980]

The real ``facsim design`` server (a subprocess) and Debian's Chromium through Playwright (the browser tests'
server and launcher, ``tests/fixtures/``). The link opens a face between happiness and sadness with a
left-sided AU12 added, three-quarter left; the screenshot is taken once the exact frame is on the canvas and
"Save this face" has been pressed.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

LINK = "?map=0.35,0.55&au=L12:0.3&au=5:0.2&view=three-quarter-left&skin=preset:ita-light"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", type=Path, default=REPO / "docs" / "screenshots" / "11-designer.png")
    ap.add_argument("--window", default="1400x980")
    args = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright

    from tests.fixtures.browser import launch
    from tests.fixtures.servers import DesignServer

    with tempfile.TemporaryDirectory(prefix="facsim-designer-screen-") as tmp, \
            DesignServer(Path(tmp) / "designer.log") as server:
        url = server.url
        w, h = (int(v) for v in args.window.split("x"))
        with sync_playwright() as p:
            browser = launch(p)
            page = browser.new_page(viewport={"width": w, "height": h})
            page.goto(url + "/" + LINK)
            page.wait_for_function("() => window.facsimDesigner && window.facsimDesigner.exact()", timeout=60000)
            page.click("#save-button")
            page.wait_for_selector("#saved:not([hidden])")
            page.wait_for_timeout(600)  # the header's frames/s line
            args.output.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(args.output), full_page=True)
            browser.close()
    print(args.output)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
