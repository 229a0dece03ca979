"""Lab mode: ``facsim serve --kiosk`` opens Chromium in kiosk mode on the participant-id prompt once the server
answers. The browser here is Debian's real Chromium, run headless by a wrapper (CI has no display) that dumps
the page it was sent to."""

from __future__ import annotations

import os
import stat
import time

from stimuli.errors import FacsimError
from study.commands import find_browser, kiosk_command


def test_kiosk_mode_opens_chromium_on_the_lab_prompt(chromium, web_client, make_study, serve, tmp_path):
    study = make_study("lab")
    dump, argv = tmp_path / "dom.html", tmp_path / "argv.txt"
    wrapper = tmp_path / "kiosk-browser"
    # headless Chromium cannot dump an --app window's page, so the wrapper records the kiosk flags and drops
    # --app/--kiosk; the page loaded is the URL the server passed last
    wrapper.write_text(f"""#!/bin/sh
printf '%s\\n' "$@" > {argv}
for a; do shift; case "$a" in --app=*|--kiosk) ;; *) set -- "$@" "$a" ;; esac; done
exec {chromium} --headless=new --no-sandbox --disable-gpu --dump-dom --virtual-time-budget=3000 "$@" > {dump} 2>/dev/null
""")
    wrapper.chmod(wrapper.stat().st_mode | stat.S_IXUSR)
    with serve.study(study, args=("--kiosk", "--browser", str(wrapper))) as server:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (dump.exists() and dump.stat().st_size > 0):
            time.sleep(0.2)
        args = argv.read_text().split("\n")
        assert "--kiosk" in args and f"--app={server.url}/lab" in args
        assert any(a.startswith("--user-data-dir=") for a in args)  # a fresh profile, not the user's
        page = dump.read_text()
        assert 'id="facsim-lab-form"' in page and 'id="facsim-lab-id"' in page


def test_the_kiosk_command_line_and_a_missing_browser(chromium):
    cmd = kiosk_command("/usr/bin/chromium", "http://127.0.0.1:8000/lab", "/tmp/p")
    assert cmd[0] == "/usr/bin/chromium" and "--kiosk" in cmd and cmd[-1] == "http://127.0.0.1:8000/lab"
    assert "--no-first-run" in cmd and "--disable-background-networking" in cmd
    try:
        find_browser("/no/such/browser")
    except FacsimError as exc:
        assert "/no/such/browser" in str(exc)
    else:
        raise AssertionError("a missing --browser must be an error")
    assert os.path.basename(find_browser(chromium)) in ("chromium", os.path.basename(chromium))
