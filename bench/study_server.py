#!/usr/bin/env python
"""The study server with a chosen commit mode, for ``bench/study_throughput.py``'s one-commit-per-request rows.

Usage::

    python bench/study_server.py PROTOCOL --stimuli DIR --db URL --port P --commit each [--host H]

``facsim serve`` always stores with group commit; this starts the same app (``study.server.create_app``) under
the same server settings (``study.commands.run_server``) with its store opened as ``Store(URL, commit=MODE)``,
so the benchmark can set group commit against one commit per request (``each``). The experimenter token comes
from ``$FACSIM_TOKEN`` or the database, as for ``facsim serve``.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path


def main(argv=None) -> int:
    from study.store.store import COMMIT_MODES

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("protocol", type=Path, metavar="PROTOCOL")
    ap.add_argument("--stimuli", required=True, type=Path, metavar="DIR")
    ap.add_argument("--db", required=True, metavar="URL")
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--commit", required=True, choices=COMMIT_MODES)
    args = ap.parse_args(argv)

    from study.commands import run_server
    from study.server.app import create_app, resolve_token
    from study.store import Store

    logging.basicConfig(level=logging.INFO, format="study_server: %(message)s")
    store = Store(args.db, commit=args.commit)
    try:
        digest, token = resolve_token(store)
        if token:
            print(f"study_server: experimenter token (shown once): {token}", file=sys.stderr)
        app = create_app(args.protocol, args.stimuli, store=store, token_hash_value=digest)
        print(f"study_server: storing records in {store.url} (commit {store.commit}) on {args.host}:{args.port}",
              file=sys.stderr)
        run_server(app, args.host, args.port)
    finally:
        store.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
