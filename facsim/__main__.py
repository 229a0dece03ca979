"""``python -m facsim``: the command line."""

from .cli import main

raise SystemExit(main())
