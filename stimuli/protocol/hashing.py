"""Canonical JSON and the protocol hash.

The protocol hash identifies what a protocol *means*, not how its file is written. It is the sha256 (hex) of
the canonical JSON of the validated protocol model, with every default filled in (static defaults and the
values a block inherits from ``[stimuli]``). Canonical JSON is:

* objects with their keys sorted (so neither key order in the file nor dict order matters);
* no whitespace (``separators=(",", ":")``), UTF-8, strings in Unicode NFC;
* numbers normalised: a number that is mathematically an integer is written as an integer (``1``, ``1.0`` and
  ``-0.0`` give ``1``, ``1`` and ``0``), any other number in the shortest form that reads back to the same
  IEEE-754 double (Python's ``repr``: ``0.1``), so ``0.50`` and ``.5e0`` agree; NaN and infinities are refused;
* booleans as ``true``/``false``, ``None`` as ``null``; tuples as arrays.

Comments, whitespace, key order, table style (``[a]`` against ``a = {...}``), the spelling of numbers,
names written in another case (views, recipe sets, AU tokens are normalised by the schema) and the path of
the file leave the hash unchanged; any change to a value the protocol means changes it. The schema version
(``facsim_protocol``) is part of the hashed model.

>>> canonical_json({"b": 1.0, "a": [0.5, -0.0, True, None]})
'{"a":[0.5,0,true,null],"b":1}'
>>> sha256_hex({"b": 1, "a": [0.5, 0.0, True, None]}) == sha256_hex({"a": [0.50, -0.0, True, None], "b": 1.0})
True
"""

from __future__ import annotations

import hashlib
import json
import math
import numbers
import unicodedata
from typing import Any

__all__ = ["canonical_json", "canonical_value", "sha256_hex"]

# integers beyond this are not exactly representable as doubles: keep them as they are
_EXACT = 2 ** 53


def canonical_value(value: Any) -> Any:
    """``value`` with numbers and strings normalised and containers turned into dicts and lists (see module)."""
    if value is None or isinstance(value, bool):
        return value
    if isinstance(value, str):
        return unicodedata.normalize("NFC", value)
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        x = float(value)
        if not math.isfinite(x):
            raise ValueError(f"canonical JSON cannot hold the non-finite number {x!r}")
        if x.is_integer() and abs(x) < _EXACT:
            return int(x)
        return x
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise TypeError(f"canonical JSON needs string keys, got {k!r}")
            out[unicodedata.normalize("NFC", k)] = canonical_value(v)
        return out
    if isinstance(value, (list, tuple)):
        return [canonical_value(v) for v in value]
    raise TypeError(f"canonical JSON cannot hold {type(value).__name__} {value!r}")


def canonical_json(value: Any) -> str:
    """The canonical JSON text of ``value`` (a JSON-able structure of dicts, lists, str, numbers, bool, None).

    Parameters
    ----------
    value : object
        Dicts (string keys), lists, tuples, str, int, float, bool and None, nested.

    Returns
    -------
    str
        Keys sorted, no spaces, strings NFC-normalised, non-ASCII kept, whole floats written as integers
        (the module docstring gives the rules).

    Raises
    ------
    TypeError
        A value of another type.
    ValueError
        A NaN or infinite float.
    """
    return json.dumps(canonical_value(value), sort_keys=True, separators=(",", ":"), ensure_ascii=False,
                      allow_nan=False)


def sha256_hex(value: Any) -> str:
    """sha256 (64 hex digits) of the UTF-8 bytes of :func:`canonical_json` of ``value``."""
    return hashlib.sha256(canonical_json(value).encode("utf-8")).hexdigest()
