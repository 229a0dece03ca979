"""Node.js for the tests of the browser client's ES modules (``study/web/client/``): where it is, its unit tests
(``tests/client/*.test.mjs``, node's own test runner), and the record fields the node builders declare."""

from __future__ import annotations

import functools
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CLIENT = REPO / "study" / "web" / "client"
UNIT_TESTS = sorted((REPO / "tests" / "client").glob("*.test.mjs"))
#: node:test's mock timers with the {apis, now} options came with Node 20.
NODE_MAJOR = 20


def node() -> str:
    """The ``node`` executable; skips (with the reason) where it is missing or too old."""
    exe = shutil.which("node")
    if exe is None:
        pytest.skip("the client's unit tests need Node.js (apt-get install nodejs)")
    version = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=30).stdout.strip()
    m = re.match(r"v(\d+)\.", version)
    if not m or int(m.group(1)) < NODE_MAJOR:
        pytest.skip(f"the client's unit tests need Node.js {NODE_MAJOR} or newer, not {version or 'unknown'}")
    return exe


@functools.cache
def declared_fields() -> dict:
    """kind -> the record fields its node builder declares (``FIELDS`` of ``study/web/client/builders.js``)."""
    code = "const {FIELDS} = await import(process.argv[1]); process.stdout.write(JSON.stringify(FIELDS));"
    done = subprocess.run([node(), "--input-type=module", "-e", code, (CLIENT / "builders.js").as_uri()],
                          capture_output=True, text=True, timeout=60, cwd=REPO)
    assert done.returncode == 0, f"node could not read the client's fields:\n{done.stderr}"
    return json.loads(done.stdout)


def check_declared(kind: str, data: dict, where: str = "") -> None:
    """``data`` (a stored record's data) has exactly the fields its kind declares, nested ones too."""
    declared = declared_fields()[kind]
    where = where or kind
    assert set(data) == set(declared), f"{where}: wrote {sorted(data)}, declared {sorted(declared)}"
    for name, spec in declared.items():
        value = data[name]
        if "values" in spec and isinstance(value, dict):
            for key, member in value.items():
                assert set(member) == set(spec["values"]), f"{where}.{name}.{key}: {sorted(member)}"
        if "items" in spec and isinstance(value, list):
            for i, member in enumerate(value):
                assert set(member) == set(spec["items"]), f"{where}.{name}[{i}]: {sorted(member)}"
