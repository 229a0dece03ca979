"""Reading a protocol file: TOML, the schema, the checks, and problems that name the file, key and line.

:func:`validate_file` returns every problem of a protocol at once, each a :class:`Problem` with the file, the
key path (``stimuli.blocks[1].intensities[2]``), the line where the key (or the nearest enclosing table) is
written, and a message; :func:`load_protocol` returns the validated :class:`Protocol` or raises
:class:`ProtocolError` holding the same list. Problems come from three places:

1. TOML syntax (``tomllib``; one problem, its line from the parser's message);
2. the schema (:mod:`stimuli.protocol.schema`; pydantic's errors turned into messages that name the key:
   unknown keys with a "did you mean" suggestion from :mod:`difflib`, wrong types in TOML's words, ranges);
3. the checks (:mod:`stimuli.protocol.checks`: recipe sets against expressions, the rig against AUs, the
   resolved faces, duplicates). When the schema fails, the checks still run on every block (and on the
   ``[stimuli]`` defaults) that validates alone, so one run reports as much as it can.

``tomllib`` gives no positions, so :func:`key_lines` scans the TOML text itself (tables, arrays of tables,
dotted keys, inline tables and arrays, every string form) and maps each key path to its line.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Annotated, Any, Union, get_args, get_origin

from pydantic import BaseModel, ValidationError

from .checks import Issue, check_block, check_defaults, check_item, check_protocol, key_string
from .hashing import sha256_hex
from .loaded import Problem, Protocol, ProtocolError
from .rig_view import as_rig
from .schema import (
    DESIGNS,
    RESERVED_SECTIONS,
    ContinuumBlock,
    DomainMapBlock,
    FactorialBlock,
    ListBlock,
    ListItem,
    ProtocolModel,
    StimulusDefaults,
    did_you_mean,
    fill_item,
    toml_type,
)

__all__ = ["Problem", "ProtocolError", "Protocol", "load_protocol", "validate_file", "check_file", "check_text",
           "key_lines"]


# -- line numbers ------------------------------------------------------------------------------------------------

_BARE = re.compile(r"[A-Za-z0-9_-]+")


class _Scanner:
    """A position-tracking reader of (already syntax-checked) TOML text."""

    def __init__(self, text: str):
        self.s, self.i, self.line = text, 0, 1
        self.lines: dict[tuple, int] = {}
        self.aot: dict[tuple, int] = {}  # array-of-tables path -> number of entries so far

    # characters
    def peek(self, n: int = 1) -> str:
        return self.s[self.i:self.i + n]

    def take(self, n: int = 1) -> str:
        part = self.s[self.i:self.i + n]
        self.line += part.count("\n")
        self.i += n
        return part

    def skip_blank(self) -> None:
        while self.peek() in (" ", "\t"):
            self.take()

    def skip_space(self) -> None:
        """Blanks, newlines and comments."""
        while self.i < len(self.s):
            c = self.peek()
            if c in " \t\r\n":
                self.take()
            elif c == "#":
                while self.i < len(self.s) and self.peek() != "\n":
                    self.take()
            else:
                return

    def record(self, path: tuple) -> None:
        for k in range(1, len(path) + 1):
            self.lines.setdefault(path[:k], self.line)

    # pieces
    def string(self) -> str:
        """Consume a string of any form; returns its raw text."""
        start = self.i
        quote = self.peek()
        if self.peek(3) == quote * 3:
            self.take(3)
            while self.i < len(self.s):
                if quote == '"' and self.peek() == "\\":
                    self.take(2)
                elif self.peek(3) == quote * 3:
                    self.take(3)
                    while self.peek() == quote:  # up to two quotes may end the content
                        self.take()
                    break
                else:
                    self.take()
        else:
            self.take()
            while self.i < len(self.s) and self.peek() != quote:
                self.take(2 if quote == '"' and self.peek() == "\\" else 1)
            self.take()
        return self.s[start:self.i]

    def key(self) -> tuple:
        parts = []
        while True:
            self.skip_blank()
            if self.peek() in ('"', "'"):
                raw = self.string()
                parts.append(tomllib.loads(f"k = {raw}")["k"])
            else:
                m = _BARE.match(self.s, self.i)
                if not m:
                    raise ValueError(f"no key at line {self.line}")
                parts.append(self.take(m.end() - self.i))
            self.skip_blank()
            if self.peek() != ".":
                return tuple(parts)
            self.take()

    def value(self, path: tuple) -> None:
        c = self.peek()
        if c in ('"', "'"):
            self.string()
        elif c == "[":
            self.take()
            index = 0
            while True:
                self.skip_space()
                if self.peek() == "]":
                    self.take()
                    return
                self.record(path + (index,))
                self.value(path + (index,))
                self.skip_space()
                if self.peek() == ",":
                    self.take()
                index += 1
        elif c == "{":
            self.take()
            while True:
                self.skip_space()
                if self.peek() == "}":
                    self.take()
                    return
                sub = path + self.key()
                self.record(sub)
                self.skip_blank()
                self.take()  # '='
                self.skip_blank()
                self.value(sub)
                self.skip_space()
                if self.peek() == ",":
                    self.take()
        else:
            while self.i < len(self.s) and self.peek() not in ",]}#\n":
                self.take()

    def resolve(self, names: tuple) -> tuple:
        """A header's names with the current index of every array of tables along the way."""
        out: tuple = ()
        for name in names:
            out += (name,)
            if out in self.aot:
                out += (self.aot[out] - 1,)
        return out

    def run(self) -> dict[tuple, int]:
        table: tuple = ()
        while True:
            self.skip_space()
            if self.i >= len(self.s):
                return self.lines
            if self.peek(2) == "[[":
                self.take(2)
                names = self.key()
                self.take(2)
                parent = self.resolve(names[:-1]) + (names[-1],)
                self.aot[parent] = self.aot.get(parent, 0) + 1
                table = parent + (self.aot[parent] - 1,)
                self.record(table)
            elif self.peek() == "[":
                self.take()
                table = self.resolve(self.key())
                self.take()
                self.record(table)
            else:
                path = table + self.key()
                self.record(path)
                self.skip_blank()
                self.take()  # '='
                self.skip_blank()
                self.value(path)


def key_lines(text: str) -> dict[tuple, int]:
    """Map every key path of TOML ``text`` (tuples of keys and array indices, as in pydantic's error
    locations) to the 1-based line where it is written (a table's header line, an array element's own line).
    The text must be valid TOML; on text the scanner cannot follow it returns what it found so far."""
    scanner = _Scanner(text)
    try:
        return scanner.run()
    except (ValueError, IndexError, tomllib.TOMLDecodeError):
        return scanner.lines


def _line_of(path: tuple, lines: dict[tuple, int]) -> int | None:
    for k in range(len(path), 0, -1):
        if path[:k] in lines:
            return lines[path[:k]]
    return None


# -- pydantic errors to messages -------------------------------------------------------------------------------

_TYPE_WORDS = {
    "int_type": "an integer", "int_parsing": "an integer", "int_from_float": "an integer",
    "float_type": "a number", "float_parsing": "a number", "string_type": "a string", "bool_type": "true or false",
    "list_type": "an array", "dict_type": "a table", "model_type": "a table", "model_attributes_type": "a table",
}
_BLOCK_MODELS = {"factorial": FactorialBlock, "list": ListBlock, "domain-map": DomainMapBlock,
                 "continuum": ContinuumBlock}


def _strip_tags(loc: tuple) -> tuple:
    out: list = []
    for seg in loc:
        if isinstance(seg, str) and seg in DESIGNS and out and isinstance(out[-1], int):
            continue  # the discriminator tag pydantic adds after a block's index
        out.append(seg)
    return tuple(out)


def _unwrap(tp: Any) -> Any:
    while True:
        origin = get_origin(tp)
        if origin is Annotated:
            tp = get_args(tp)[0]
        elif origin is Union and type(None) in get_args(tp) and len(get_args(tp)) == 2:
            tp = next(a for a in get_args(tp) if a is not type(None))
        else:
            return tp


def _keys_of(model: type[BaseModel]) -> list[str]:
    return [f.alias or name for name, f in model.model_fields.items()]


def _model_at(loc: tuple) -> type[BaseModel] | None:
    """The model class whose table sits at ``loc`` (pydantic's location, discriminator tags included)."""
    tp: Any = ProtocolModel
    for seg in loc:
        tp = _unwrap(tp)
        if isinstance(seg, int):
            if get_origin(tp) is not list:
                return None
            tp = get_args(tp)[0]
        elif get_origin(_unwrap(tp)) is Union:
            members = [m for m in get_args(_unwrap(tp)) if isinstance(m, type) and issubclass(m, BaseModel)]
            tp = next((m for m in members if seg in get_args(m.model_fields["design"].annotation)), None)
            if tp is None:
                return None
        elif isinstance(tp, type) and issubclass(tp, BaseModel):
            field = next((f for n, f in tp.model_fields.items() if (f.alias or n) == seg), None)
            if field is None:
                return None
            tp = field.annotation
        else:
            return None
    tp = _unwrap(tp)
    return tp if isinstance(tp, type) and issubclass(tp, BaseModel) else None


def _message(err: dict, path: tuple) -> tuple[tuple, str]:
    """``(key path, message)`` for one pydantic error (``path`` is its location without tags)."""
    kind, ctx, value = err["type"], err.get("ctx") or {}, err.get("input")
    last = path[-1] if path else ""
    if kind == "missing":
        if path == ("facsim_protocol",):
            return path, "missing the schema version: write `facsim_protocol = 1` at the top of the file"
        if len(path) == 1:
            return path, f"missing required table `[{last}]`"
        return path, f"missing required key `{last}`"
    if kind == "extra_forbidden":
        parent = path[:-1]
        if len(parent) == 1 and parent[0] in RESERVED_SECTIONS:
            return path, (f"unknown key `{last}`: [{parent[0]}] is reserved for {RESERVED_SECTIONS[parent[0]]} "
                          f"and defines no keys yet")
        model = _model_at(tuple(err["loc"][:-1]))
        valid = _keys_of(model) if model else []
        hint = did_you_mean(last, valid)
        if hint:
            return path, f"unknown key `{last}`; {hint.strip()}"
        return path, f"unknown key `{last}`" + (f"; valid keys: {', '.join(valid)}" if valid else "")
    if kind == "union_tag_invalid":
        return path + ("design",), (f"unknown design {ctx.get('tag')!r}; {did_you_mean(ctx.get('tag'), DESIGNS)}"
                                    f"valid values: {', '.join(DESIGNS)}")
    if kind == "union_tag_not_found":
        if not isinstance(value, dict):
            return path, f"a block must be a table, got {toml_type(value)}"
        return path + ("design",), f"missing required key `design` (one of {', '.join(DESIGNS)})"
    if kind == "literal_error":
        if path == ("facsim_protocol",):
            return path, (f"unsupported protocol schema version {value!r}; this facsim reads version 1 "
                          f"(`facsim_protocol = 1`)")
        expected = re.findall(r"'([^']*)'", ctx.get("expected", "")) or [ctx.get("expected", "")]
        hint = did_you_mean(value, expected) if isinstance(value, str) else ""
        return path, f"must be one of {ctx.get('expected')}; {hint}got {value!r}"
    if kind == "value_error":
        return path, str(ctx.get("error", err["msg"]))
    if kind == "list_type" and isinstance(value, dict):
        header = ".".join(str(seg) for seg in path if isinstance(seg, str))
        return path, f"must be an array, got a table: write each entry as a [[{header}]] table (double brackets)"
    if kind in _TYPE_WORDS:
        return path, f"must be {_TYPE_WORDS[kind]}, got {toml_type(value)} ({value!r})"
    if kind in ("greater_than_equal", "greater_than", "less_than_equal", "less_than"):
        words = {"greater_than_equal": ("at least", "ge"), "greater_than": ("more than", "gt"),
                 "less_than_equal": ("at most", "le"), "less_than": ("less than", "lt")}[kind]
        return path, f"must be {words[0]} {ctx.get(words[1])}, got {value!r}"
    if kind == "too_short":
        return path, f"needs at least {ctx.get('min_length')} item(s), got {ctx.get('actual_length')}"
    if kind == "too_long":
        return path, f"takes at most {ctx.get('max_length')} item(s), got {ctx.get('actual_length')}"
    if kind == "finite_number":
        return path, f"must be a finite number, got {value!r}"
    return path, err["msg"]


def _schema_issues(exc: ValidationError) -> list[Issue]:
    return [_message(err, _strip_tags(tuple(err["loc"]))) for err in exc.errors()]


def _pruned(model: type[BaseModel], raw: object, context: dict) -> tuple[BaseModel | None, set]:
    """``raw`` validated as ``model``; failing that, validated once more without the keys that had errors:
    ``(model or None, the removed keys)``."""
    if not isinstance(raw, dict):
        return None, set()
    try:
        return model.model_validate(raw, context=context), set()
    except ValidationError as exc:
        bad = {err["loc"][0] for err in exc.errors() if err["loc"]}
    try:
        return model.model_validate({k: v for k, v in raw.items() if k not in bad}, context=context), bad
    except ValidationError:
        return None, bad


def _partial_checks(data: dict, rig) -> list[Issue]:
    """The checks on whatever validates (with its bad keys removed) when the whole protocol does not.

    A part with bad keys gets only the recipe-set checks (the other rules may depend on the removed keys), and
    none where its own recipe set is bad or missing (no set is guessed)."""
    stimuli = data.get("stimuli")
    if not isinstance(stimuli, dict):
        return []
    context = {"rig": as_rig(rig)}
    defaults, bad = _pruned(StimulusDefaults, {k: v for k, v in stimuli.items() if k != "blocks"}, context)
    if defaults is None or "recipes" in bad:
        return []
    issues = check_defaults(defaults)
    blocks = stimuli.get("blocks")
    for i, raw in enumerate(blocks if isinstance(blocks, list) else []):
        model = _BLOCK_MODELS.get(raw.get("design")) if isinstance(raw, dict) else None
        if model is ListBlock:
            items = raw.get("items")
            for j, raw_item in enumerate(items if isinstance(items, list) else []):
                item, bad = _pruned(ListItem, raw_item, context)
                if item is not None and "recipes" not in bad:
                    issues += check_item(fill_item(item, defaults), item, ("stimuli", "blocks", i, "items", j),
                                         membership_only=bool(bad))
        elif model is not None:
            block, bad = _pruned(model, raw, context)
            if block is not None and "recipes" not in bad:
                issues += check_block(block, defaults, i, membership_only=bool(bad))
    return issues


# -- the entry points ------------------------------------------------------------------------------------------

def _syntax_problem(file: str, exc: Exception) -> Problem:
    text = str(exc)
    m = re.search(r"\(at line (\d+), column (\d+)\)", text)
    if m:
        text = text[:m.start()].rstrip() + f" (column {m.group(2)})"
        return Problem(file, "", int(m.group(1)), f"TOML syntax: {text}")
    return Problem(file, "", None, f"TOML syntax: {text}")


def check_text(text: str, file: str = "<protocol>", *, path: "str | Path | None" = None,
               rig=None) -> tuple[Protocol | None, list[Problem], list]:
    """Validate protocol ``text``: ``(protocol or None, problems, requests)``; ``file`` names it in problems.

    ``rig`` is the :class:`~stimuli.rig.FaceRig` the AUs and faces are checked on (default: the packaged head).
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        return None, [_syntax_problem(file, exc)], []
    lines = key_lines(text)
    model, requests = None, []
    try:
        model = ProtocolModel.model_validate(data, context={"rig": as_rig(rig)})
    except ValidationError as exc:
        issues = _schema_issues(exc) + _partial_checks(data, rig)
    else:
        issues, requests = check_protocol(model, rig)
    problems: list[Problem] = []
    for key_path, message in issues:
        problem = Problem(file, key_string(key_path), _line_of(key_path, lines), message)
        if problem not in problems:
            problems.append(problem)
    problems.sort(key=lambda p: p.line or 0)
    if problems:
        return None, problems, []
    protocol = Protocol(Path(path if path is not None else file), model, sha256_hex(model.canonical()),
                        tuple(requests))
    return protocol, [], requests


def check_file(path: "str | Path", *, rig=None) -> tuple[Protocol | None, list[Problem], list]:
    """Validate the protocol file at ``path``: ``(protocol or None, problems, requests)``.

    Parameters
    ----------
    path : path
        A protocol TOML file (UTF-8).
    rig : FaceRig, optional
        The rig the AUs and resolved faces are checked on (default the packaged head).

    Returns
    -------
    protocol : Protocol or None
        The validated protocol, or ``None`` when there are problems.
    problems : list of Problem
        Every problem found (an unreadable or non-UTF-8 file, TOML syntax, schema, names, the rig's AUs,
        resolved faces, duplicates), in line order; ``[]`` for a valid file.
    requests : list of StimulusRequest
        The checked requests with their resolved faces (``[]`` when there are problems).
    """
    file = str(path)
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        return None, [Problem(file, "", None, f"cannot read the protocol: {exc.strerror or exc}")], []
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        return None, [Problem(file, "", line, "the file is not UTF-8 text (TOML files are UTF-8)")], []
    return check_text(text, file, path=path, rig=rig)


def validate_file(path: "str | Path", *, rig=None) -> list[Problem]:
    """Every problem of the protocol file at ``path`` (``[]`` if it is valid): schema, names, the rig's AUs,
    resolved faces and duplicates.

    Parameters
    ----------
    path : path
        A protocol TOML file (UTF-8).
    rig : FaceRig, optional
        The rig the AUs and resolved faces are checked on (default the packaged head).

    Returns
    -------
    list of Problem
        In line order; an unreadable file is one problem, not an exception.
    """
    return check_file(path, rig=rig)[1]


def load_protocol(path: "str | Path", *, rig=None) -> Protocol:
    """The validated protocol at ``path``; raises :class:`ProtocolError` listing every problem.

    Parameters
    ----------
    path : path
        A protocol TOML file (UTF-8).
    rig : FaceRig, optional
        The rig the AUs and resolved faces are checked on (default the packaged head).

    Returns
    -------
    Protocol
        With its canonical hash and the checked requests (each with its resolved face).

    Raises
    ------
    ProtocolError
        The file cannot be read or is invalid; ``problems`` lists every :class:`Problem` (file, key path,
        line, message).
    """
    protocol, problems, _ = check_file(path, rig=rig)
    if problems:
        raise ProtocolError(problems)
    return protocol
