"""The request bodies the participant API accepts, one strict model each: unknown keys, wrong types, NaN and
oversized values are refused (422) before anything is stored.

Every string a client sends (platform parameters, browser strings, free text, answers, the keys of its maps)
is refused when it holds a control character other than tab, newline and carriage return (:data:`CONTROLS`:
U+0000-U+0008, U+000B, U+000C, U+000E-U+001F, U+007F-U+009F): a NUL makes an exported CSV a binary file, and
no keyboard types the others. They are refused, not stripped, so a stored text is always the text sent (the
browser client removes them from what a participant types before it records it).

A record's ``data`` is checked twice: here against the model of its node's kind (:data:`RECORD_MODELS`), then
against the node itself (:func:`check_against_node`: a choice index within the buttons shown, the ratings
the node asked for, values within their scales).
"""

from __future__ import annotations

import math
import re
from typing import Annotated, Any, Literal, NamedTuple, Optional, Union

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, StrictBool, StrictFloat, StrictInt, StrictStr

from ..plan.nodes import GATES

__all__ = ["SessionBody", "RecordsBody", "RecordBody", "RECORD_MODELS", "NodeSpec", "check_against_node",
           "MAX_RECORDS", "CONTROLS"]

#: Records in one POST.
MAX_RECORDS = 100
#: The characters no text a client sends may hold: the C0 and C1 controls and DEL, but tab, newline and CR.
CONTROLS = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x9f]")


def _plain(text: str) -> str:
    found = CONTROLS.search(text)
    if found:
        raise ValueError(f"holds the control character U+{ord(found.group()):04X} at position {found.start()} "
                         "(only tab, newline and carriage return are accepted)")
    return text


Plain = Annotated[StrictStr, AfterValidator(_plain)]
Short = Annotated[Plain, Field(max_length=200)]
Text = Annotated[Plain, Field(max_length=5000)]
Number = Union[StrictInt, StrictFloat]
Ms = Optional[Annotated[Number, Field(ge=-1e12, le=1e13)]]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


class ClientInfo(_Strict):
    user_agent: Annotated[Plain, Field(max_length=1000)] = ""
    screen_width: Optional[StrictInt] = None
    screen_height: Optional[StrictInt] = None
    window_width: Optional[StrictInt] = None
    window_height: Optional[StrictInt] = None
    device_pixel_ratio: Optional[Number] = None
    language: Short = ""
    timezone: Short = ""


class Resume(_Strict):
    session: Annotated[Plain, Field(min_length=1, max_length=64)]
    key: Annotated[Plain, Field(min_length=1, max_length=128)]


class SessionBody(_Strict):
    """``POST /api/sessions``: the study link's parameters, the browser, and (on a return) the stored key."""

    params: Annotated[dict[Annotated[Plain, Field(max_length=64)], Short], Field(max_length=20)]
    client: ClientInfo = Field(default_factory=ClientInfo)
    resume: Optional[Resume] = None


class Consent(_Strict):
    consent: StrictBool


class BrowserCheck(_Strict):
    width: Optional[StrictInt] = None
    height: Optional[StrictInt] = None
    browser: Optional[Short] = None
    browser_version: Optional[Short] = None
    mobile: Optional[StrictBool] = None
    os: Optional[Short] = None
    fullscreen: Optional[StrictBool] = None
    vsync_rate: Optional[Number] = None
    passed: StrictBool


class Fullscreen(_Strict):
    fullscreen: StrictBool


class Instructions(_Strict):
    rt: Ms = None
    view_history: Annotated[list[dict[Short, Union[Number, Short, None]]], Field(max_length=200)] = Field(
        default_factory=list)


class Demographics(_Strict):
    responses: Annotated[dict[Short, Union[Number, Short, None]], Field(max_length=50)]


class RatingData(_Strict):
    value: Optional[Number]
    start: Optional[Number] = None
    moved: Optional[StrictBool] = None
    rt: Ms = None


Frames = Optional[Annotated[StrictInt, Field(ge=0, le=1_000_000)]]


class Trial(_Strict):
    choice: Optional[Annotated[StrictInt, Field(ge=0, le=100)]]
    rt: Ms
    rt_apex: Ms = None
    onset: Ms = None
    apex_onset: Ms = None
    offset: Ms = None
    duration: Ms = None
    frame_interval: Ms = None
    frames_presented: Frames = None
    frames_dropped: Frames = None
    frames_repeated: Frames = None
    timing_source: Optional[Literal["requestVideoFrameCallback", "requestAnimationFrame"]] = None
    ratings: Annotated[dict[Short, RatingData], Field(max_length=10)] = Field(default_factory=dict)
    free_text: Optional[Text] = None
    fullscreen_exits: Annotated[StrictInt, Field(ge=0, le=100000)] = 0
    simulated: StrictBool = False


class Break(_Strict):
    rt: Ms = None


#: The model of a record's ``data`` for each kind of node that records.
RECORD_MODELS: dict[str, type[_Strict]] = {
    "consent": Consent,
    "browser-check": BrowserCheck,
    "fullscreen": Fullscreen,
    "instructions": Instructions,
    "demographics": Demographics,
    "trial": Trial,
    "break": Break,
}


class RecordBody(_Strict):
    node: Annotated[StrictInt, Field(ge=0, le=1_000_000)]
    data: dict[str, Any]
    client_time: Optional[Number] = None


class RecordsBody(_Strict):
    """``POST /api/sessions/{id}/records``: 1 to :data:`MAX_RECORDS` records."""

    records: Annotated[list[RecordBody], Field(min_length=1, max_length=MAX_RECORDS)]


class NodeSpec(NamedTuple):
    """What checking a record needs of its plan node, as a tuple of plain values: a server caches one per node
    of every active session, and tuples of atoms are not tracked by Python's garbage collector (a cache of
    plan dicts made full collections take hundreds of milliseconds under load)."""

    index: int
    kind: str
    record: bool
    phase: Optional[str]
    n_choices: int
    ratings: tuple  # ((name, low, high), ...): a slider's min..max, a Likert scale's 1..points
    free_text: bool
    gate: Optional[str]  # a gate's field that must be true to go on (study.plan.nodes), else None

    @classmethod
    def of(cls, node: dict) -> "NodeSpec":
        ratings = tuple((r["name"], r["min"], r["max"]) for r in node.get("ratings", ()))
        # plans stored before nodes named their gate: the gates of their kind
        gate = node.get("gate", GATES.get(node["kind"]))
        return cls(node["index"], node["kind"], bool(node.get("record")), node.get("phase"),
                   len(node.get("choices", ())), ratings, node.get("free_text") is not None, gate)


def check_against_node(data: BaseModel, node: NodeSpec) -> Optional[str]:
    """Why a validated record does not fit the node it claims to answer, or ``None``."""
    if node.kind != "trial":
        return None
    if data.choice is not None and data.choice >= node.n_choices:
        return f"choice {data.choice} is not one of the {node.n_choices} buttons of node {node.index}"
    asked = {name: (low, high) for name, low, high in node.ratings}
    for name, rating in data.ratings.items():
        if name not in asked:
            return f"node {node.index} asks for no rating {name!r}"
        value = rating.value
        if value is None:
            continue
        if not math.isfinite(float(value)):
            return f"rating {name!r} is not a finite number"
        low, high = asked[name]
        if not low <= value <= high:
            return f"rating {name!r} = {value} lies outside {low}..{high}"
    if data.free_text is not None and not node.free_text:
        return f"node {node.index} asks for no free text"
    return None


Kind = Literal["consent", "browser-check", "fullscreen", "instructions", "demographics", "trial", "break"]
