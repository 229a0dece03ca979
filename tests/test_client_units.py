"""The browser client's modules without a browser: their unit tests under Node's test runner (the outbox's
retries, backoff, acknowledgement, resend after reload and refusals, with a fake fetch, fake timers and a fake
localStorage; the node builders' records), and the record fields the builders declare against the server's
validation of each kind of record (:data:`study.server.bodies.RECORD_MODELS`)."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from study.server.bodies import RECORD_MODELS

REPO = Path(__file__).resolve().parents[1]
UNIT_TESTS = sorted((REPO / "tests" / "client").glob("*.test.mjs"))


def test_the_client_modules_pass_their_node_unit_tests(node):
    assert UNIT_TESTS, "no tests/client/*.test.mjs"
    try:
        done = subprocess.run([node, "--test", "--test-reporter=tap", *map(str, UNIT_TESTS)], cwd=REPO,
                              capture_output=True, text=True, timeout=300)
    except subprocess.TimeoutExpired as exc:  # a send loop that never yields to the timers hangs the runner
        pytest.fail(f"node --test did not finish within 300 s:\n{(exc.stdout or b'')[-6000:]}")
    out = done.stdout + done.stderr
    assert done.returncode == 0, f"node --test failed:\n{out[-12000:]}"
    counts = {k: int(v) for k, v in re.findall(r"^# (tests|pass|fail) (\d+)$", out, re.M)}
    assert counts.get("fail") == 0 and counts.get("tests", 0) >= 50 and counts["pass"] == counts["tests"], out[-3000:]


def _types(schema: dict, defs: dict) -> set[str]:
    """The JSON types a (pydantic) JSON schema admits; "number" stands for integers too."""
    if "$ref" in schema:
        return _types(defs[schema["$ref"].rsplit("/", 1)[-1]], defs)
    if "anyOf" in schema:
        out = set().union(*(_types(s, defs) for s in schema["anyOf"]))
    else:
        out = {schema["type"]}
    return out - {"integer"} if "number" in out else out


def _declared_types(spec: dict) -> set[str]:
    return {spec["type"]} | ({"null"} if spec.get("nullable") else set())


def _resolve(schema: dict, defs: dict) -> dict:
    return defs[schema["$ref"].rsplit("/", 1)[-1]] if "$ref" in schema else schema


def _compare(declared: dict, schema: dict, defs: dict, where: str) -> None:
    """Declared fields against an object schema: the same names and types where the schema names its
    properties; where it is a free dict (``additionalProperties``), types it admits."""
    schema = _resolve(schema, defs)
    if "properties" in schema:
        props = schema["properties"]
        assert set(declared) == set(props), f"{where}: the client declares {sorted(declared)}, the server " \
                                             f"validates {sorted(props)}"
        assert schema.get("additionalProperties") is False, f"{where}: the server would take other fields"
        for name, spec in declared.items():
            prop = props[name]
            assert _declared_types(spec) == _types(prop, defs), \
                f"{where}.{name}: declared {_declared_types(spec)}, validated {_types(prop, defs)}"
            if "values" in spec:
                _compare(spec["values"], prop["additionalProperties"], defs, f"{where}.{name}{{}}")
            if "items" in spec:
                _compare(spec["items"], prop["items"], defs, f"{where}.{name}[]")
    else:
        admitted = _types(schema["additionalProperties"], defs)
        admitted |= {"integer"} if "number" in admitted else set()
        for name, spec in declared.items():
            assert _declared_types(spec) <= admitted, f"{where}.{name}: declared {_declared_types(spec)}, " \
                                                      f"the server admits {admitted}"


def test_every_recording_kind_declares_the_fields_the_server_validates(declared_fields):
    fields = declared_fields
    assert set(RECORD_MODELS) <= set(fields), f"no client builder for {set(RECORD_MODELS) - set(fields)}"
    for kind, declared in fields.items():
        if kind not in RECORD_MODELS:
            assert declared == {}, f"{kind} declares fields, but the server takes no {kind} record"
            continue
        schema = RECORD_MODELS[kind].model_json_schema()
        _compare(declared, schema, schema.get("$defs", {}), kind)
    # what the comparison reaches into: the trial's ratings and the instructions' pages
    assert set(fields["trial"]["ratings"]["values"]) == {"value", "start", "moved", "rt"}
    assert set(fields["instructions"]["view_history"]["items"]) == {"page_index", "viewing_time"}
