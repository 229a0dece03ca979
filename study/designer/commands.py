"""``facsim design [--port P]``: the expression designer on this machine, opened in the browser."""

from __future__ import annotations

import sys
import threading
from pathlib import Path

__all__ = ["register"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "design", help="the expression designer: the domain control map and AU sliders, live in the browser",
        description="Serve the expression designer and open it in the browser. Move the cursor over the seed "
                    "paper's domain control map (Algorithm 1), set action units, skin, tints, view and light, and "
                    "watch the face re-render with the renderer that makes stimuli. 'Save this face' gives the "
                    "protocol item, the 'facsim render' command and the image. (facsim serve offers the same "
                    "page at /experimenter/design, behind the experimenter token.)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1, this machine only)")
    p.add_argument("--port", type=int, default=8010, help="port (default 8010)")
    p.add_argument("--rig", type=Path, metavar="PATH", help="a rig .npz file (default: the packaged CC0 head)")
    p.add_argument("--no-browser", action="store_true", help="print the address only; open no browser")
    p.set_defaults(func=_cmd_design)


def _cmd_design(args) -> int:
    import uvicorn

    from stimuli.rig import FaceRig
    from study.commands import wait_until_up

    from .app import create_design_app

    rig = FaceRig.load(args.rig) if args.rig else FaceRig.default()
    app = create_design_app(rig)
    url = f"http://{'127.0.0.1' if args.host in ('0.0.0.0', '::') else args.host}:{args.port}"
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print("facsim design: warning: listening beyond this machine with no token; facsim serve offers the "
              "designer behind the experimenter token", file=sys.stderr)
    print(f"facsim design: {url}/", flush=True)
    if not args.no_browser:
        def open_browser():
            import webbrowser

            if wait_until_up(url, timeout=30) == "up":
                webbrowser.open(url + "/")

        threading.Thread(target=open_browser, daemon=True).start()
    uvicorn.run(app, host=args.host, port=args.port, log_level="warning")
    return 0
