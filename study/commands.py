"""``facsim serve PROTOCOL --stimuli DIR`` and ``facsim export -o DIR``.

``facsim serve`` checks the protocol, the stimulus set and the client, opens the store, prints the study link
(and, on the first run, the experimenter token), and serves under uvicorn until Ctrl-C. With ``--kiosk`` it
also opens Chromium in kiosk mode on the lab page, which asks for the participant id.

With ``--workers N`` it serves from N processes on one socket (uvicorn's own supervisor, which replaces a
worker that dies): the protocol, the set and the token are checked once in the parent, then each worker opens
its own store (``WORKER_ENV`` carries what it needs) and builds the app from the caches the check left. Every
worker follows the database, never another worker (see "Several server processes" in the README).

``facsim export`` writes the tidy table, the raw records and the data dictionary in a Psych-DS folder.

``facsim design`` serves the expression designer on this machine and opens it in the browser.

``facsim data delete --db URL --participant ID`` deletes one participant's data (an audit entry records it),
``facsim data audit`` prints the audit log, ``facsim data recruitment`` pauses, resumes or closes a study
(:mod:`study.store.control`).
"""

from __future__ import annotations

import argparse
import gc
import json
import logging
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
import webbrowser
from pathlib import Path

from stimuli.errors import FacsimError
from stimuli.rig import FaceRig

__all__ = ["register", "kiosk_command", "find_browser", "wait_until_up", "run_server", "run_workers", "worker_app",
           "DEFAULT_DB", "WORKER_ENV"]

DEFAULT_DB = "sqlite:///facsim-study.db"
#: uvicorn's keep-alive (s): longer than its default of 5 s, which lets connections close under a client that
#: is about to reuse them (the client retries, but a read error costs it a round trip).
KEEP_ALIVE_S = 75
#: The environment variable through which ``facsim serve --workers N`` hands each worker its study (JSON).
WORKER_ENV = "FACSIM_SERVE_WORKER"
#: How long a worker keeps trying to open the store (s): one that starts in place of a dead worker while the
#: database is briefly unreachable would otherwise fail its start, and uvicorn's supervisor then stops them all.
WORKER_STORE_WAIT_S = 60.0


def register(subparsers) -> None:
    """Add ``serve``, ``export``, ``design`` and ``data`` to the ``facsim`` command line."""
    p = subparsers.add_parser(
        "serve", help="serve a study to participants' browsers (jsPsych), storing every record durably",
        description="Serve PROTOCOL's study with the stimulus set in DIR (made by 'facsim stimuli'). Records go "
                    "to the database (SQLite by default, PostgreSQL by URL) and are acknowledged only once "
                    "durable. The experimenter dashboard is at /experimenter (token: $FACSIM_TOKEN, or the one "
                    "printed on the first run).")
    p.add_argument("protocol", type=Path, metavar="PROTOCOL", help="the protocol file (.toml)")
    p.add_argument("--stimuli", required=True, type=Path, metavar="DIR", help="the stimulus-set folder")
    p.add_argument("--db", default=os.environ.get("FACSIM_DB", DEFAULT_DB), metavar="URL",
                   help=f"sqlite:///FILE or postgresql://USER:PASS@HOST/DB (default $FACSIM_DB or {DEFAULT_DB})")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1; 0.0.0.0 for "
                                                        "every interface, behind a TLS proxy online)")
    p.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    p.add_argument("--workers", type=_workers, default=1, metavar="N",
                   help="serve from N processes on one port (default 1); every process works from the database, "
                        "so they may also run on several hosts behind one proxy")
    p.add_argument("--forwarded-allow-ips", metavar="IPS",
                   default=os.environ.get("FORWARDED_ALLOW_IPS", "127.0.0.1,::1"),
                   help="the proxies whose X-Forwarded-For and X-Forwarded-Proto are believed, comma-separated "
                        "(default $FORWARDED_ALLOW_IPS or 127.0.0.1,::1: a TLS proxy on this machine)")
    p.add_argument("--kiosk", action="store_true",
                   help="lab mode: also open Chromium in kiosk mode on the participant-id prompt")
    p.add_argument("--browser", metavar="PATH", help="the browser for --kiosk (default: chromium on PATH)")
    p.add_argument("--new-token", action="store_true", help="make and print a new experimenter token")
    p.set_defaults(func=_cmd_serve)

    p = subparsers.add_parser(
        "export", help="export a study's records: the tidy table, raw JSONL, Psych-DS layout",
        description="Write the records in the database to DIR as a Psych-DS dataset: dataset_description.json "
                    "(every column documented), data/ (the tidy table, one row per face shown) and raw_data/ "
                    "(every record and session as JSON lines).")
    p.add_argument("--db", default=os.environ.get("FACSIM_DB", DEFAULT_DB), metavar="URL",
                   help=f"the study database, which must exist (default $FACSIM_DB or {DEFAULT_DB})")
    p.add_argument("-o", "--output", required=True, type=Path, metavar="DIR")
    p.add_argument("--study", metavar="NAME", help="only this study (default: every study in the database)")
    p.set_defaults(func=_cmd_export)
    _register_design(subparsers)
    _register_data(subparsers)


def find_browser(given: str | None = None) -> str:
    """The browser for kiosk mode: ``given``, else the first of chromium, chromium-browser, google-chrome."""
    if given:
        if shutil.which(given) or Path(given).is_file():
            return shutil.which(given) or given
        raise FacsimError(f"--browser {given!r} was not found")
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    raise FacsimError("--kiosk needs Chromium: install Debian's 'chromium' package or pass --browser PATH")


def kiosk_command(browser: str, url: str, profile: str, *, extra: tuple[str, ...] = ()) -> list[str]:
    """The command line that opens ``url`` full-screen in kiosk mode with a fresh profile."""
    return [browser, "--kiosk", f"--app={url}", f"--user-data-dir={profile}", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync",
            "--noerrdialogs", "--disable-translate", "--overscroll-history-navigation=0", *extra, url]


def wait_until_up(url: str, timeout: float = 30.0, proc: "subprocess.Popen | None" = None) -> str:
    """Poll ``url``'s ``/healthz`` until it answers 200: ``"up"``; ``"exited"`` if ``proc`` (the server's
    process, when given) ends first; ``"timeout"`` after ``timeout`` seconds."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if proc is not None and proc.poll() is not None:
            return "exited"
        try:
            with urllib.request.urlopen(url + "/healthz", timeout=1) as r:
                if r.status == 200:
                    return "up"
        except OSError:
            time.sleep(0.1)
    return "timeout"


def _workers(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if not 1 <= n <= 64:
        raise argparse.ArgumentTypeError(f"must be a whole number from 1 to 64, got {text!r}")
    return n


def _quiet_collector() -> None:
    # Everything loaded so far (the libraries, the protocol, the catalogue) lives as long as the server:
    # keep it out of the garbage collector's full collections, which otherwise scan it all and stall
    # every request for hundreds of milliseconds under load.
    # Full collections also come 100 times less often than CPython's default (every 1,000 rather than 10
    # middle-generation collections): a request's garbage is freed by reference counting, so cycles are
    # rare, and one full pass under load costs a whole batch of requests their latency.
    gc.collect()
    gc.freeze()
    gc.set_threshold(700, 10, 1000)


def run_server(app, host: str, port: int, forwarded_allow_ips: str = "127.0.0.1,::1") -> None:
    """Serve ``app`` under uvicorn until Ctrl-C, as ``facsim serve`` does; a request from one of
    ``forwarded_allow_ips`` (a proxy) has the client address and scheme its ``X-Forwarded-*`` headers give."""
    import uvicorn  # the server itself: only for the commands that serve

    config = uvicorn.Config(app, host=host, port=port, timeout_keep_alive=KEEP_ALIVE_S, proxy_headers=True,
                            forwarded_allow_ips=forwarded_allow_ips, access_log=False, log_level="warning",
                            lifespan="on")
    _quiet_collector()
    uvicorn.Server(config).run()


def run_workers(study: dict, host: str, port: int, workers: int,
                forwarded_allow_ips: str = "127.0.0.1,::1") -> None:
    """Serve ``study`` (the keys :func:`worker_app` reads) from ``workers`` uvicorn processes on one socket
    until Ctrl-C (``forwarded_allow_ips`` as for :func:`run_server`). uvicorn's supervisor binds the socket,
    starts the workers (fresh interpreters: nothing of this process, its threads or its connections is
    inherited) and starts a new one when one dies."""
    import uvicorn

    os.environ[WORKER_ENV] = json.dumps(study)
    uvicorn.run(f"{__name__}:worker_app", factory=True, host=host, port=port, workers=workers,
                timeout_keep_alive=KEEP_ALIVE_S, proxy_headers=True, forwarded_allow_ips=forwarded_allow_ips,
                access_log=False, log_level="warning", lifespan="on")


def worker_app():
    """The study app of one ``facsim serve --workers N`` process, from :data:`WORKER_ENV` (``protocol``,
    ``stimuli``, ``db``, ``token_hash``): its own store on the shared database, the caches the parent's
    check left; a store that cannot be opened is tried again every 2 s for :data:`WORKER_STORE_WAIT_S`. uvicorn
    calls it in each worker (``factory=True``)."""
    from .server.app import create_app
    from .store import StoreError

    raw = os.environ.get(WORKER_ENV)
    if not raw:
        raise FacsimError(f"worker_app runs in a facsim serve --workers process; ${WORKER_ENV} is not set")
    study = json.loads(raw)
    logging.basicConfig(level=logging.INFO, format=f"facsim serve (worker {os.getpid()}): %(message)s")
    deadline = time.monotonic() + WORKER_STORE_WAIT_S
    while True:
        try:
            app = create_app(study["protocol"], study["stimuli"], db_url=study["db"],
                             token_hash_value=study["token_hash"])
            break
        except StoreError as exc:  # the parent opened it: this is a blip of the database or the network
            if time.monotonic() > deadline:
                raise
            logging.getLogger("facsim.study").warning("%s; trying again in 2 s", exc)
            time.sleep(2.0)
    _quiet_collector()
    return app


def _cmd_serve(args) -> int:
    # the server, the store (SQLAlchemy) and the catalogue are imported when a command runs, not for --help
    from .server.app import create_app, resolve_token
    from .store import Store

    logging.basicConfig(level=logging.INFO, format="facsim serve: %(message)s")
    store = Store(args.db)
    try:
        digest, token = resolve_token(store, new=args.new_token)
        app = create_app(args.protocol, args.stimuli, store=store, token_hash_value=digest)
        if args.workers > 1:  # checked (and the caches made) once here; each worker opens its own store
            store.close()
            app = None
        base = f"http://{'127.0.0.1' if args.host in ('0.0.0.0', '::') else args.host}:{args.port}"
        print(f"facsim serve: study at {base}/study, lab prompt at {base}/lab, dashboard at {base}/experimenter",
              file=sys.stderr)
        print(f"facsim serve: storing records in {store.url}", file=sys.stderr)
        if token:
            print(f"facsim serve: experimenter token (shown once; keep it, or set FACSIM_TOKEN): {token}",
                  file=sys.stderr)
        browser = None
        if args.kiosk:
            exe = find_browser(args.browser)
            profile = tempfile.mkdtemp(prefix="facsim-kiosk-")

            def launch():
                nonlocal browser
                if wait_until_up(base) == "up":
                    browser = subprocess.Popen(kiosk_command(exe, f"{base}/lab", profile),
                                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

            threading.Thread(target=launch, daemon=True).start()
        if args.workers > 1:
            print(f"facsim serve: {args.workers} worker processes", file=sys.stderr)
            run_workers({"protocol": str(args.protocol.resolve()), "stimuli": str(args.stimuli.resolve()),
                         "db": _absolute(args.db), "token_hash": digest}, args.host, args.port, args.workers,
                        args.forwarded_allow_ips)
        else:
            run_server(app, args.host, args.port, args.forwarded_allow_ips)
        if browser is not None and browser.poll() is None:
            browser.terminate()
    finally:
        store.close()
    return 0


def _absolute(url: str) -> str:
    """``url`` with a relative SQLite path made absolute, so that a worker opens the same file wherever it runs."""
    from sqlalchemy.engine import make_url

    if "://" not in url:
        url = "sqlite:///" + url
    parsed = make_url(url)
    if parsed.get_backend_name() == "sqlite" and parsed.database:
        return parsed.set(database=str(Path(parsed.database).resolve())).render_as_string(hide_password=False)
    return url


def _cmd_export(args) -> int:
    from .export import write_dataset  # pandas and the store: only when the command runs
    from .store import Store

    with Store(args.db, create=False) as store:  # a mistyped URL must not export a new, empty database
        folder = write_dataset(store, args.output, study=args.study)
    print(folder)
    return 0


def _register_design(subparsers) -> None:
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
    import uvicorn  # the server: only for the command that serves

    from .designer.app import create_design_app  # the designer's routes and render process: likewise

    rig = FaceRig.load(args.rig) if args.rig else FaceRig.default()
    app = create_design_app(rig)
    url = f"http://{'127.0.0.1' if args.host in ('0.0.0.0', '::') else args.host}:{args.port}"
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print("facsim design: warning: listening beyond this machine with no token; facsim serve offers the "
              "designer behind the experimenter token", file=sys.stderr)
    print(f"facsim design: {url}/", flush=True)
    if not args.no_browser:
        def open_browser():
            if wait_until_up(url, timeout=30) == "up":
                webbrowser.open(url + "/")

        threading.Thread(target=open_browser, daemon=True).start()
    uvicorn.run(app, host=args.host, port=args.port, log_level="warning")
    return 0


def _register_data(subparsers) -> None:
    p = subparsers.add_parser(
        "data", help="a study's data: delete one participant's, the audit log, pause or close recruitment",
        description="Act on the stored data of a study database. Every deletion and recruitment change writes an "
                    "entry to the audit log (when, who, which session, how many records; never the data).")
    sub = p.add_subparsers(dest="data_command", required=True, metavar="ACTION")
    db = dict(default=os.environ.get("FACSIM_DB", DEFAULT_DB), metavar="URL",
              help=f"the study database, which must exist (default $FACSIM_DB or {DEFAULT_DB})")
    d = sub.add_parser("delete", help="delete one participant's records, plan and platform id (a tombstone stays)",
                       description="Delete the data of the participant ID: a session id, or a platform id (every "
                                   "session of that platform id: one per protocol version). The records, plan and "
                                   "platform id go; the session's tombstone (id, when, 'deleted') and an audit "
                                   "entry stay. An unknown ID changes nothing (exit status 2).")
    d.add_argument("--db", **db)
    d.add_argument("--participant", required=True, metavar="ID", help="a session id or a platform participant id")
    d.add_argument("--study", metavar="NAME", help="only sessions of this study")
    d.set_defaults(func=_cmd_data_delete)
    a = sub.add_parser("audit", help="print the audit log as JSON lines, newest first")
    a.add_argument("--db", **db)
    a.add_argument("--study", metavar="NAME", help="only this study's entries")
    a.set_defaults(func=_cmd_data_audit)
    r = sub.add_parser("recruitment", help="print, pause, resume or close a study's recruitment",
                       description="Without ACTION, print the study's recruitment state (open, paused, closed). "
                                   "pause: new participants see a 'paused' page; resume: open again; close: no "
                                   "new participant ever (final). Started sessions can finish in every state.")
    r.add_argument("action", nargs="?", choices=("pause", "resume", "close"), metavar="ACTION",
                   help="pause, resume or close")
    r.add_argument("--db", **db)
    r.add_argument("--study", required=True, metavar="NAME", help="the study's name")
    r.set_defaults(func=_cmd_data_recruitment)


def _cli_origin() -> str:
    import getpass
    import socket

    try:
        user = getpass.getuser()
    except Exception:  # noqa: BLE001 - no user name in this environment
        user = "unknown"
    return f"{user}@{socket.gethostname()}"


def _cmd_data_delete(args) -> int:
    from .store import Store
    from .store.control import erase_session_sync, find_sessions

    with Store(args.db, create=False) as store:
        for found in find_sessions(store, args.participant, args.study):  # raises, changing nothing, if none
            erased = erase_session_sync(store, found["id"], status="deleted", actor="cli", origin=_cli_origin())
            what = (f"was a tombstone already ({erased.status}); nothing to delete" if erased.already
                    else f"deleted: {erased.records} records")
            print(f"session {found['id']} (study {found['study']}) {what}")
    return 0


def _cmd_data_audit(args) -> int:
    import json

    from .store import Store
    from .store.control import audit_log

    with Store(args.db, create=False) as store:
        for entry in audit_log(store, args.study):
            print(json.dumps(entry, sort_keys=True))
    return 0


def _cmd_data_recruitment(args) -> int:
    from .store import Store
    from .store.control import recruitment, set_recruitment

    with Store(args.db, create=False) as store:
        if args.action is None:
            print(recruitment(store, args.study))
            return 0
        state = {"pause": "paused", "resume": "open", "close": "closed"}[args.action]
        print(set_recruitment(store, args.study, state, actor="cli", origin=_cli_origin()))
    return 0
