"""Where the designer's URL becomes a face: the page state, its query string, and what "Save this face" gives.

The designer page keeps its whole state in the URL's query string, with the names and spellings of
``facsim render``'s options, so a link opens the same face and the same state can be rendered from the
command line::

    ?recipes=alkawaz2015&map=0.3,0.5&au=L12:0.400&au=4B&view=frontal&light=neutral&skin=preset:ita-light

=============  ===================================================================================================
key            value
=============  ===================================================================================================
``recipes``    recipe set (``alkawaz2015``, ``emfacs``); default ``alkawaz2015``
``map``        ``X,Y`` in -1..1: a point of the domain control map (Algorithm 1); default ``0,0`` (neutral)
``poles``      the map's four pole expressions at +y, -y, +x, -x; default ``happiness,anger,sadness,fear``
``expression`` ``NAME[:INTENSITY]`` from the recipe set, instead of a map point (at most one of the two)
``au``         an extra action unit (``12C``, ``L14A``, ``25:0.400``), repeatable, added on top
``identity``   a named identity (``facsim identities list``; default ``base``, the rig's own face);
               ``calibrate`` ``1`` scales AU weights per identity (``--calibrate-intensity``)
``view``       one of the renderer's views; ``light`` one of its light presets
``skin``       ``preset:NAME``, ``L=..,a=..,b=..`` or ``melanin=..,haemoglobin=..``; default the default skin
``tint``       a regional tint (``anger-flush:0.6``, ``cheeks:da=+8``), repeatable
``size``       image side in pixels, 64..1024 (default 512); ``background`` grey 0..255 or ``#RRGGBB``
               (default 188); ``mask`` ``1`` for the oval mask
``motion``     ``static`` (default) or ``dynamic``: the face moves over a timeline (:class:`Motion`); given any
               of the timeline keys below, ``dynamic`` unless ``motion`` says otherwise
``rise``       the timeline's onset, apex hold and offset, whole ms (``facsim animate``'s defaults 500, 1000,
``apex``       500); ``easing`` ``natural``, ``linear``, ``smoothstep`` or ``sigmoid:SLOPE``; ``fps`` frames a
``offset``     second, 1..120 (default 30); ``delays`` per-AU delays ``CODE:MS,CODE:MS`` (``6:150``)
``frame``      the frame shown, an index of the frame grid ``t_k = 1000 k / fps`` ms; none: the still face
=============  ===================================================================================================

A dynamic state's :meth:`DesignState.timeline` is the :class:`~stimuli.motion.Timeline` that ``facsim animate``
makes of :meth:`DesignState.animate_command`: an expression (or AUs) rises from neutral, a map point moves from
the map's centre (neutral) to the point and back along a path (:meth:`Timeline.path
<stimuli.motion.Timeline.path>`, the point times the envelope). Frames are drawn from
:meth:`Timeline.face_at <stimuli.motion.Timeline.face_at>`: the easing is computed here, never in the page.

:meth:`DesignState.from_query` checks every value with the same parsers as the command line and the protocol
loader, and raises :class:`StateError` naming the key and the value, so a bad link gives a clear message.
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass, replace
from fractions import Fraction
from typing import Mapping, Sequence
from urllib.parse import urlencode

from stimuli.blend.domain_map import DEFAULT_POLES
from stimuli.errors import FacsimError
from stimuli.face import Expression, FaceSpec, parse_map_point, parse_poles, resolve
from stimuli.facs.au_table import AU_TABLE
from stimuli.facs.notation import canonical_token, parse_au
from stimuli.facs.recipes import expression_names, recipe_set_names
from stimuli.identity import get_identity, identity_rig
from stimuli.identity.calibration import calibration_factors
from stimuli.motion import FPS_RANGE, Easing, Phases, Timeline, map_path, parse_easing, staggered
from stimuli.picture.options import RenderOptions, parse_background
from stimuli.protocol._base import did_you_mean
from stimuli.rig import FaceRig

__all__ = ["DesignState", "Motion", "StateError", "KEYS", "TIMELINE_KEYS", "SIZE_RANGE"]

#: The timeline's keys (a dynamic state's; ``frame`` is the frame shown, not part of the stimulus).
TIMELINE_KEYS = ("motion", "rise", "apex", "offset", "easing", "fps", "delays", "frame")
KEYS = ("recipes", "map", "poles", "expression", "au", "identity", "calibrate", "view", "light", "skin", "tint",
        "size", "background", "mask") + TIMELINE_KEYS
_REPEATED = ("au", "tint")
SIZE_RANGE = (64, 1024)
_DEFAULT_BACKGROUND = "188"


class StateError(FacsimError):
    """A bad value in the designer's state; ``key`` names the query key."""

    def __init__(self, key: str, message: str):
        super().__init__(f"{key}: {message}")
        self.key = key


def _one(params: Mapping[str, Sequence[str]], key: str) -> str | None:
    values = params.get(key) or []
    if len(values) > 1:
        raise StateError(key, f"given {len(values)} times; give it once")
    return values[0] if values else None


def _number_text(x: float) -> str:
    text = repr(float(x))
    return text[:-2] if text.endswith(".0") else text


def _whole_ms(key: str, text: str) -> int:
    try:
        value = int(text.strip())
    except ValueError:
        raise StateError(key, f"must be a whole number of ms, got {text!r}") from None
    if not 0 <= value <= 60000:
        raise StateError(key, f"must lie in 0..60000 ms, got {value}")
    return value


@dataclass(frozen=True)
class Motion:
    """A dynamic face's timing, as ``facsim animate`` takes it and a protocol's timeline keys hold it.

    Attributes
    ----------
    rise, apex, offset : int
        Onset, apex hold and offset in whole ms (``facsim animate``'s ``--rise``, ``--apex``, ``--offset``).
    easing : Easing
    fps : int
        Frames a second in :data:`~stimuli.motion.FPS_RANGE`.
    delays : tuple of (int, int)
        Per-AU start delays ``(FACS code, ms)``, by code (``--au-timing CODE:delay=MS``).
    """

    rise: int = 500
    apex: int = 1000
    offset: int = 500
    easing: Easing = Easing()
    fps: int = 30
    delays: tuple = ()

    @classmethod
    def from_query(cls, params: Mapping[str, Sequence[str]]) -> "Motion | None":
        """The timing of a parsed query, or ``None`` for a still face (see the module docstring)."""
        motion = _one(params, "motion")
        given = [k for k in TIMELINE_KEYS[1:] if k in params]
        if motion not in (None, "static", "dynamic"):
            raise StateError("motion", f"must be static or dynamic, got {motion!r}")
        if motion == "static":
            if given:
                raise StateError(given[0], "a static face has no timeline; leave it out or give motion=dynamic")
            return None
        if motion is None and not given:
            return None
        kw = {}
        for key in ("rise", "apex", "offset"):
            text = _one(params, key)
            if text is not None:
                kw[key] = _whole_ms(key, text)
        easing = _one(params, "easing")
        if easing is not None:
            try:
                kw["easing"] = parse_easing(easing)
            except (FacsimError, ValueError) as exc:
                raise StateError("easing", str(exc)) from None
        fps = _one(params, "fps")
        if fps is not None:
            lo, hi = FPS_RANGE
            if not fps.strip().isdigit() or not lo <= int(fps) <= hi:
                raise StateError("fps", f"must be a whole number of frames a second in {lo}..{hi}, got {fps!r}")
            kw["fps"] = int(fps)
        delays = _one(params, "delays")
        if delays is not None:
            kw["delays"] = _parse_delays(delays)
        return cls(**kw)

    @property
    def phases(self) -> Phases:
        """The main envelope."""
        return Phases(rise=self.rise, apex=self.apex, offset=self.offset, easing=self.easing)

    @property
    def longest_delay(self) -> int:
        """The longest per-AU delay (ms), 0 without delays."""
        return max((ms for _, ms in self.delays), default=0)

    def envelopes(self) -> tuple:
        """``(main, {code: envelope})``: the envelopes of the AUs, delayed ones starting later and all leaving
        the apex together, as a protocol's clip moves (:func:`stimuli.motion.staggered`)."""
        return staggered(self.phases, self.delays)

    def delays_text(self) -> str:
        """``CODE:MS,...`` as the query holds it."""
        return ",".join(f"{code}:{ms}" for code, ms in self.delays)


def _parse_delays(text: str) -> tuple:
    out = {}
    for item in filter(None, (t.strip() for t in text.split(","))):
        code, sep, ms = item.partition(":")
        try:
            n = int(code.strip().upper().removeprefix("AU"))
        except ValueError:
            n = None
        if not sep or n is None:
            raise StateError("delays", f"expected CODE:MS,CODE:MS (e.g. 6:150), got {item!r}")
        if n not in AU_TABLE:
            raise StateError("delays", f"unknown AU code {n} in {item!r}")
        if n in out:
            raise StateError("delays", f"AU{n} is delayed twice")
        out[n] = _whole_ms("delays", ms)
    return tuple(sorted(out.items()))


@dataclass(frozen=True)
class DesignState:
    """One face on the designer page: what to draw (:class:`~stimuli.face.FaceSpec`), how (the render options),
    and the spellings it was given in (the expression with its intensity as typed, ``background`` as typed);
    for a dynamic face its timing (``motion``) and the frame shown (``frame``, an index of the frame grid)."""

    face: FaceSpec
    options: RenderOptions
    background_text: str = _DEFAULT_BACKGROUND
    identity: str = "base"
    calibrate: bool = False
    expression_text: str | None = None
    motion: Motion | None = None
    frame: int | None = None

    # ------------------------------------------------------------------ reading
    @classmethod
    def from_query(cls, params: Mapping[str, Sequence[str]], rig=None) -> "DesignState":
        """Read a parsed query string (``{key: [values]}``, as :func:`urllib.parse.parse_qs` gives); raises
        :class:`StateError` for an unknown key or a bad value, naming the key."""
        for key in params:
            if key not in KEYS:
                raise StateError(key, f"unknown key{did_you_mean(key, KEYS)}; the keys are {', '.join(KEYS)}")
        recipes = _one(params, "recipes") or FaceSpec().recipes
        if recipes not in recipe_set_names():
            raise StateError("recipes", f"unknown recipe set {recipes!r}; valid: {', '.join(recipe_set_names())}")
        face = FaceSpec(recipes=recipes)
        map_text, expression = _one(params, "map"), _one(params, "expression")
        if map_text is not None and expression is not None:
            raise StateError("map", "give a map point or an expression, not both")
        if map_text is not None:
            try:
                point = parse_map_point(map_text)
            except FacsimError as exc:
                raise StateError("map", str(exc)) from None
            if not all(-1.0 <= c <= 1.0 for c in point):
                raise StateError("map", f"x and y must lie in -1..1, got {map_text!r}")
            face = replace(face, map_point=point)
        poles = _one(params, "poles")
        if poles is not None:
            try:
                names = parse_poles(poles)
            except FacsimError as exc:
                raise StateError("poles", str(exc)) from None
            valid = expression_names(recipes)
            for name in names:
                if name not in valid:
                    raise StateError("poles", f"{name!r} is not an expression of {recipes}; valid: {', '.join(valid)}")
            face = replace(face, poles=names)
        expression_text = None
        if expression is not None:
            try:
                parsed = Expression.parse(expression, recipes)
            except FacsimError as exc:
                raise StateError("expression", str(exc)) from None
            level = expression.partition(":")[2].strip()
            level = level.upper() if level.isalpha() else level
            expression_text = f"{parsed.name}:{level}" if level else parsed.name
            face = replace(face, expression=parsed)
        aus = []
        for token in params.get("au", []):
            try:
                aus.append(parse_au(token))
            except FacsimError as exc:
                raise StateError("au", str(exc)) from None
        # the protocol's order (AUs combine order-free), so a saved item loads as this very face
        face = replace(face, aus=tuple(sorted(aus, key=lambda a: (a.code, a.side or "", a.weight))))
        options = cls._options(params)
        identity = (_one(params, "identity") or "base").strip().lower()
        try:
            identity = get_identity(identity).name  # the library's check: its message lists the valid names
        except FacsimError as exc:
            raise StateError("identity", str(exc)) from None
        calibrate = _one(params, "calibrate")
        if calibrate not in (None, "0", "1"):
            raise StateError("calibrate", f"must be 0 or 1, got {calibrate!r}")
        motion = Motion.from_query(params)
        frame = _one(params, "frame")
        if frame is not None:
            if not frame.strip().isdigit():
                raise StateError("frame", f"must be a frame index 0, 1, 2, ..., got {frame!r}")
            frame = int(frame)
        state = cls(face, options, _one(params, "background") or _DEFAULT_BACKGROUND, identity, calibrate == "1",
                    expression_text, motion, frame)
        state.check(rig)
        return state

    # ------------------------------------------------------------------ the timeline
    def timeline(self) -> Timeline:
        """The dynamic face's :class:`~stimuli.motion.Timeline` (what :meth:`animate_command` makes).

        Raises
        ------
        StateError
            A static state, or a delay for an AU the face does not move (key ``delays``).
        """
        if self.motion is None:
            raise StateError("motion", "a static face has no timeline")
        m, f = self.motion, self.face
        try:  # the protocol's dynamic stimuli move the same way (stimuli.protocol.design.MotionSpec)
            return Timeline.of_face(f, m.phases, m.delays)
        except FacsimError as exc:
            raise StateError("delays" if m.delays and "own timing" in str(exc) else "motion", str(exc)) from None

    def path_points(self) -> tuple:
        """A map point's movement: from the map's centre at 0 ms to the point at the rise's end, held over the
        apex, back to the centre over the offset (a zero-length phase leaves its point out); ``(x, y, ms)``
        (:func:`stimuli.motion.map_path`, as a protocol's dynamic map point moves)."""
        m = self.motion
        return map_path(self.face.map_point or (0.0, 0.0), m.phases, m.delays)

    def frame_times(self) -> list[Fraction]:
        """The frame grid (ms, exact): ``1000 k / fps`` up to the clip's end."""
        return self.timeline().frame_times(self.motion.fps)

    def time_ms(self) -> Fraction | None:
        """The time of the frame shown (ms, exact), or ``None`` for the still face."""
        return None if self.frame is None else Fraction(1000 * self.frame, self.motion.fps)

    def timeline_fields(self) -> dict | None:
        """What the page's timeline controls show: the frame grid's length, its last time, and when the
        apex is reached and left (ms); ``None`` for a static state."""
        if self.motion is None:
            return None
        timeline = self.timeline()
        times = timeline.frame_times(self.motion.fps)
        onset = self.motion.rise + self.motion.longest_delay
        return {"frames": len(times), "end_ms": float(timeline.end_ms), "last_ms": float(times[-1]),
                "apex_onset_ms": float(onset), "apex_end_ms": float(onset + self.motion.apex)}

    def rig_for(self, rig=None):
        """The rig this state's face is drawn on: ``rig`` (default: the packaged head) with the identity."""
        return identity_rig(rig or FaceRig.default(), self.identity)

    def resolve(self, rig=None):
        """``(rig, resolved face)``: the face resolved on :meth:`rig_for` with the identity's intensity
        calibration when asked for; for a dynamic state with a ``frame``, the timeline's face at its time."""
        base = rig or FaceRig.default()
        calibration = calibration_factors(base, self.identity) if self.calibrate else None
        if self.frame is not None:  # the frame as `facsim animate` draws it (stimuli.commands.face_rig's rig)
            faced = self.rig_for(base)
            return faced, self.timeline().face_at(self.time_ms(), faced, calibration=calibration)
        return self.rig_for(base), resolve(self.face, base, calibration=calibration)

    @staticmethod
    def _options(params) -> RenderOptions:
        kw = {}
        for key in ("view", "light", "skin"):
            value = _one(params, key)
            if value is not None:
                kw[key] = value
        size = _one(params, "size")
        if size is not None:
            try:
                kw["size"] = int(size)
            except ValueError:
                raise StateError("size", f"must be a whole number of pixels, got {size!r}") from None
            lo, hi = SIZE_RANGE
            if not lo <= kw["size"] <= hi:
                raise StateError("size", f"must lie in {lo}..{hi}, got {kw['size']}")
        background = _one(params, "background")
        if background is not None:
            if background.strip().lower() == "transparent":
                raise StateError("background", "the designer shows opaque backgrounds: a grey level 0..255 or #RRGGBB")
            try:
                kw["background"] = parse_background(background)
            except FacsimError as exc:
                raise StateError("background", str(exc)) from None
        else:
            kw["background"] = parse_background(_DEFAULT_BACKGROUND)
        mask = _one(params, "mask")
        if mask is not None:
            if mask not in ("0", "1"):
                raise StateError("mask", f"must be 0 or 1, got {mask!r}")
            kw["mask"] = mask == "1"
        kw["tints"] = tuple(params.get("tint", ()))
        options = RenderOptions(**kw)
        for key, check in (("view", lambda: RenderOptions(view=options.view).validate()),
                           ("light", lambda: RenderOptions(light=options.light).validate()),
                           ("skin", lambda: RenderOptions(skin=options.skin).validate()),
                           ("tint", options.validate)):
            try:
                check()
            except (FacsimError, ValueError) as exc:
                raise StateError(key, str(exc)) from None
        return options

    def check(self, rig=None) -> None:
        """Resolve the face on ``rig`` (default: the packaged head), so an AU the rig cannot show is a
        :class:`StateError` now rather than a failed frame."""
        try:
            self.rig_for(rig)
        except FacsimError as exc:
            raise StateError("identity", str(exc)) from None
        try:
            self.resolve(rig)
        except FacsimError as exc:
            raise StateError("au" if self.face.aus else "expression", str(exc)) from None
        if self.motion is not None:
            n = len(self.frame_times())
            if self.frame is not None and self.frame >= n:
                raise StateError("frame", f"the clip has frames 0..{n - 1} at {self.motion.fps} frames a second, "
                                          f"got {self.frame}")

    # ------------------------------------------------------------------ writing
    def fields(self) -> dict:
        """The state as a JSON-able dict of query keys (canonical values), what the page sets its controls from."""
        f = self.face
        o = self.options
        return {"recipes": f.recipes, "map": list(f.map_point) if f.map_point else None, "poles": list(f.poles),
                "expression": self.expression_text, "au": [canonical_token(a) for a in f.aus],
                "identity": self.identity,
                "calibrate": self.calibrate, "view": o.view, "light": o.light, "skin": o.skin,
                "tint": list(o.tints), "size": o.size, "background": self.background_text, "mask": o.mask,
                **self._motion_fields()}

    def _motion_fields(self) -> dict:
        m = self.motion
        if m is None:
            return {"motion": "static", "rise": None, "apex": None, "offset": None, "easing": None, "fps": None,
                    "delays": {}, "frame": None}
        return {"motion": "dynamic", "rise": m.rise, "apex": m.apex, "offset": m.offset, "easing": m.easing.token(),
                "fps": m.fps, "delays": {str(c): ms for c, ms in m.delays}, "frame": self.frame}

    def pairs(self) -> list[tuple[str, str]]:
        """The query's ``(key, value)`` pairs in :data:`KEYS` order, defaults left out."""
        f, o = self.face, self.options
        out: list[tuple[str, str]] = []
        if f.recipes != FaceSpec().recipes:
            out.append(("recipes", f.recipes))
        if f.map_point is not None:
            out.append(("map", ",".join(_number_text(c) for c in f.map_point)))
        if tuple(f.poles) != DEFAULT_POLES:
            out.append(("poles", ",".join(f.poles)))
        if self.expression_text is not None:
            out.append(("expression", self.expression_text))
        out += [("au", canonical_token(a)) for a in f.aus]
        if self.identity != "base":
            out.append(("identity", self.identity))
        if self.calibrate:
            out.append(("calibrate", "1"))
        defaults = RenderOptions()
        for key in ("view", "light"):
            if getattr(o, key) != getattr(defaults, key):
                out.append((key, getattr(o, key)))
        if o.skin is not None:
            out.append(("skin", o.skin))
        out += [("tint", t) for t in o.tints]
        if o.size != defaults.size:
            out.append(("size", str(o.size)))
        if self.background_text != _DEFAULT_BACKGROUND:
            out.append(("background", self.background_text))
        if o.mask:
            out.append(("mask", "1"))
        m = self.motion
        if m is not None:
            out.append(("motion", "dynamic"))
            defaults = Motion()
            for key in ("rise", "apex", "offset"):
                if getattr(m, key) != getattr(defaults, key):
                    out.append((key, str(getattr(m, key))))
            if m.easing != defaults.easing:
                out.append(("easing", m.easing.token()))
            if m.fps != defaults.fps:
                out.append(("fps", str(m.fps)))
            if m.delays:
                out.append(("delays", m.delays_text()))
            if self.frame is not None:
                out.append(("frame", str(self.frame)))
        return out

    def query(self) -> str:
        """The canonical query string (no leading ``?``)."""
        return urlencode(self.pairs(), safe=",:;=")

    def render_command(self, output: str = "face.png") -> str:
        """The ``facsim render`` command line that draws the same pixels (of the still face: a dynamic
        state's apex)."""
        return shlex.join(["facsim", "render", *self._face_args(still=True), "-o", output])

    def _face_args(self, still: bool) -> list[str]:
        args = []
        pairs = [(k, v) for k, v in self.pairs() if k not in TIMELINE_KEYS]
        if not any(key == "background" for key, _ in pairs):
            # the page's default grey is the protocol's (#bcbcbc); `facsim render`'s own default is linear 0.5
            pairs.append(("background", self.background_text))
        for key, value in pairs:
            if key == "map" and not still:
                continue  # the path, with the timing
            # one word per option: a value may start with "-" (map=-0.4,0.6); mask and calibrate are flags
            flag = {"mask": "--mask", "calibrate": "--calibrate-intensity"}.get(key)
            args.append(flag or f"--{key}={value}")
        return args

    def animate_command(self, output: str = "clip.webm") -> str:
        """The ``facsim animate`` command line that makes this dynamic face's clip (every frame the pixels
        the designer draws for it); a map point moves along ``--path`` (:meth:`path_points`)."""
        m = self.motion
        if m is None:
            raise StateError("motion", "a static face has no clip; give motion=dynamic")
        args = ["facsim", "animate", *self._face_args(still=False)]
        if self.timeline().kind == "path":
            args.append("--path=" + ";".join(f"{_number_text(x)},{_number_text(y)}@{t}"
                                             for x, y, t in self.path_points()))
        # the envelopes written out: the undelayed AUs hold the longest delay longer, so that all leave together
        main, own = m.envelopes()
        args += [f"--rise={m.rise}", f"--apex={_number_text(main.apex)}", f"--offset={m.offset}",
                 f"--easing={m.easing.token()}"]
        args += [f"--au-timing={code}:delay={ms},apex={_number_text(own[code].apex)}" for code, ms in m.delays]
        args.append(f"--fps={m.fps}")
        return shlex.join(args + ["-o", output])

    def protocol_item(self) -> str:
        """A ``[[stimuli.blocks.items]]`` table (TOML) for a ``design = "list"`` block; a dynamic face adds the
        timeline keys (``motion = "dynamic"``, ``rise``, ``apex``, ``offset``, ``easing``, ``fps``, ``delays``)."""
        f, o = self.face, self.options

        def q(text: str) -> str:
            return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'

        lines = ["[[stimuli.blocks.items]]"]
        if self.expression_text is not None:
            name, _, level = self.expression_text.partition(":")
            lines.append(f"expression = {q(name)}")
            if level:
                lines.append(f"intensity = {level if not level.isalpha() else q(level)}")
        if f.map_point is not None:
            lines.append(f"map = [{', '.join(repr(float(c)) for c in f.map_point)}]")
            lines.append(f"poles = [{', '.join(q(p) for p in f.poles)}]")
        if f.aus:
            lines.append(f"aus = [{', '.join(q(canonical_token(a)) for a in f.aus)}]")
        if self.identity != "base":
            lines.append(f"identity = {q(self.identity)}")
        lines += [f"recipes = {q(f.recipes)}", f"view = {q(o.view)}", f"light = {q(o.light)}",
                  f"size = {o.size}", f"background = {q(self._background_hex())}", f"mask = {str(o.mask).lower()}"]
        if o.skin is not None:
            lines.append(f"skin = {q(o.skin)}")
        if o.tints:
            lines.append(f"tints = [{', '.join(q(t) for t in o.tints)}]")
        m = self.motion
        if m is not None:  # the timeline keys of issue 21's protocol, one level each
            lines += ['motion = "dynamic"', f"rise = {m.rise}", f"apex = {m.apex}", f"offset = {m.offset}",
                      f"easing = {q(m.easing.token())}", f"fps = {m.fps}"]
            if m.delays:
                lines.append("delays = { " + ", ".join(f'"{c}" = {ms}' for c, ms in m.delays) + " }")
        text = "\n".join(lines) + "\n"
        if self.calibrate:  # a setting of the whole stimulus set, not of one item
            text = "# with calibrate_intensity = true in [stimuli]\n" + text
        return text

    def _background_hex(self) -> str:
        text = self.background_text.strip().lower()
        if text.startswith("#"):
            return text
        level = int(text)
        return "#" + f"{level:02x}" * 3
