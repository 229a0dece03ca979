"""Where a face changes over time: a :class:`Timeline` gives the face, and so the shape weights, at any time.

Three kinds of movement, each a constructor:

- :meth:`Timeline.expression`: neutral -> expression (and/or an AU set) -> neutral. Every AU of the recipe
  and every extra AU follows the main :class:`~stimuli.motion.timing.Phases`, or its own (``au_phases``, so
  AU6 can follow AU12 in a Duchenne smile). A face that is one step ``t`` of a morph continuum unfolds the
  same way: the blend ``(1-t)A + tB`` with both ends at their intensity times the main envelope.
- :meth:`Timeline.morph`: expression A -> B along the morph continuum (Eq. 1): the position ``t`` follows the
  envelope (rise: A to B, apex: B held, offset: back to A).
- :meth:`Timeline.path`: a path over the domain control map (Algorithm 1) through points at given times, eased
  between them. :func:`map_path` is the path of one map point moving like an expression (from the map's
  centre, the neutral face, to the point and back).

:meth:`Timeline.of_face` picks the kind for a still face that is to move like an expression (what a
protocol's dynamic stimulus and the designer's dynamic face both use).

Extra AUs (head codes 51-58 give head motion) and blinks (AU45, :class:`~stimuli.motion.timing.Blinks`) add
to any kind. At time ``t`` the timeline makes a plain :class:`~stimuli.face.FaceSpec` (:meth:`Timeline.spec_at`:
the AU weights scaled by their envelopes, the morph position, the map point) and resolves it with
:func:`~stimuli.face.resolve`, the code path of ``facsim render``, so a frame is exactly the still picture
of its weights. Frames are sampled at ``t_k = k / fps`` exactly (:meth:`Timeline.frame_times`, Fractions).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction
from typing import Iterable, Iterator

import numpy as np

from ..blend.domain_map import DEFAULT_POLES
from ..errors import FACSError, UnknownNameError
from ..face import Expression, FaceSpec, Morph, ResolvedFace, resolve
from ..facs.au_table import AU_TABLE
from ..facs.notation import AUSpec, format_au
from ..facs.recipes import recipe_activations
from .easing import Easing
from .timing import Blinks, Phases, staggered, to_ms

__all__ = ["Timeline", "Frame", "KINDS", "FPS_RANGE", "map_path"]

#: The kinds of movement.
KINDS = ("expression", "morph", "path")
#: Frame rates accepted (whole frames a second, inclusive).
FPS_RANGE = (1, 120)
_BLINK = 45


def map_path(point, phases: Phases = Phases(), delays=()) -> tuple:
    """The path of a map point moving like an expression: from the map's centre ``(0, 0)`` (the neutral face
    of Algorithm 1) at 0 ms to ``point`` at the end of the rise, held over the apex, back to the centre over
    the offset.

    With per-AU delays (of the face's extra AUs) the point holds the longest delay longer, so that it leaves
    with the delayed AUs (:func:`~stimuli.motion.staggered`). A zero-length phase leaves its point out (the
    later point wins at the same time), so the path's times increase.

    Parameters
    ----------
    point : (float, float)
        The map point, each coordinate in [-1, 1].
    phases : Phases
        Rise, apex hold and offset (ms); its delay is not used.
    delays : iterable of (int, number)
        ``(AU code, ms)``: only the longest is used.

    Returns
    -------
    tuple of (float, float, Fraction)
        ``(x, y, t_ms)`` for :meth:`Timeline.path`.
    """
    x, y = (float(c) for c in point)
    longest = max((to_ms(ms, f"the delay of AU{code}") for code, ms in delays), default=Fraction(0))
    hold = phases.apex + longest  # the point leaves with the delayed AUs
    points = [(0.0, 0.0, Fraction(0)), (x, y, phases.rise), (x, y, phases.rise + hold)]
    if phases.offset:
        points.append((0.0, 0.0, phases.rise + hold + phases.offset))
    out: list = []
    for p in points:
        if out and out[-1][2] == p[2]:
            out[-1] = p  # the later point wins at the same time
        else:
            out.append(p)
    return tuple(out)


@dataclass(frozen=True)
class Frame:
    """One sampled frame: its index, exact time and resolved face.

    Attributes
    ----------
    index : int
    time_ms : Fraction
        ``1000 * index / fps`` exactly.
    face : ResolvedFace
    """

    index: int
    time_ms: Fraction
    face: ResolvedFace

    def record(self, target_names) -> dict:
        """JSON-ready: index, time (ms as a float and exactly as ``N/D``), the AU activations, the non-zero
        shape weights, expression weights and head pose."""
        f = self.face
        return {"index": self.index, "time_ms": float(self.time_ms), "time_ms_exact": str(self.time_ms),
                "au": [format_au(a) for a in f.activations if a.weight > 0],
                "shape_weights": {str(n): round(float(w), 6) for n, w in zip(target_names, f.shape_weights) if w},
                "expression_weights": {k: round(float(v), 6) for k, v in f.expression_weights.items()},
                "head_pose": f.head_pose}


@dataclass(frozen=True)
class Timeline:
    """How a face's weights change over time; see the module docstring and the constructors.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    face : FaceSpec
        The face at its apex: an expression and extra AUs; for ``morph`` the two ends (``face.morph``, its
        ``t`` the position held over the apex); for ``path`` the recipe set and poles.
    phases : Phases
        The main envelope.
    au_phases : tuple of (int, Phases)
        Per-AU envelopes by FACS code (both sides), replacing ``phases`` for those AUs.
    points : tuple of (float, float, Fraction)
        The path's map points ``(x, y, t_ms)``, times increasing (``path`` only).
    blinks : Blinks or None
    duration : Fraction or None
        The clip's length in ms; default the end of the last movement.
    """

    kind: str
    face: FaceSpec
    phases: Phases = Phases()
    au_phases: tuple = ()
    points: tuple = ()
    blinks: Blinks | None = None
    duration: Fraction | None = None
    _apex: tuple = field(default=(), init=False, repr=False, compare=False)  # the moving AUs at their apex

    # --------------------------------------------------------------------------------------- constructors

    @classmethod
    def expression(cls, face: FaceSpec, phases: Phases = Phases(), *, au_phases: dict | None = None,
                   blinks: Blinks | None = None, duration=None) -> "Timeline":
        """Neutral -> ``face`` -> neutral.

        Parameters
        ----------
        face : FaceSpec
            An expression and/or extra AUs, or a morph step (``face.morph``: both ends' intensities follow
            ``phases``, its position ``t`` stays); no map point (:meth:`path`).
        phases : Phases
            The main envelope (every AU without its own).
        au_phases : dict of int -> Phases, optional
            Envelopes of single AUs by FACS code.
        blinks : Blinks, optional
        duration : number, optional
            The clip's length in ms (default: the last movement's end).

        Returns
        -------
        Timeline

        Raises
        ------
        stimuli.errors.FACSError
            An unknown recipe set, expression or AU, an AU timed that the face does not have, a map point in
            ``face``; ValueError for bad durations.
        """
        if face.map_point is not None:
            raise FACSError("an expression timeline takes an expression, AUs or a morph step, not a map point "
                            "(a map point moves along a path)")
        if face.expression is None and face.morph is None and not face.aus:
            raise FACSError("an expression timeline needs an expression, AUs or a morph step to move")
        return cls._make("expression", face, phases, au_phases, (), blinks, duration)

    @classmethod
    def morph(cls, a: Expression, b: Expression, phases: Phases = Phases(), *, recipes: str = "alkawaz2015",
              aus: Iterable[AUSpec] = (), au_phases: dict | None = None, blinks: Blinks | None = None,
              duration=None, t: float = 1.0) -> "Timeline":
        """Expression ``a`` -> ``b`` -> ``a`` along the morph continuum: the position follows ``phases``
        (times ``t``: the position the rise reaches).

        Parameters
        ----------
        a, b : Expression
            The continuum's ends, from ``recipes``.
        phases : Phases
            Rise (a to b), apex (b held), offset (back to a; 0 ends the clip at b).
        recipes : str
        aus : iterable of AUSpec
            Extra AUs, moving with ``phases`` or their ``au_phases``.
        au_phases, blinks, duration
            As for :meth:`expression`.
        t : float
            The position held over the apex, in (0, 1] (default 1: ``b``); a protocol's continuum step t with
            ``morph_motion = "a-to-b"``.

        Returns
        -------
        Timeline

        Raises
        ------
        stimuli.errors.FACSError
            An unknown recipe set, expression or AU, ``t`` outside (0, 1]; ValueError for bad durations.
        """
        t = float(t)
        if not 0.0 < t <= 1.0:
            raise FACSError(f"a morph timeline's apex position t must lie in (0, 1], got {t}")
        face = FaceSpec(recipes=recipes, aus=tuple(aus), morph=Morph(a, b, t))
        return cls._make("morph", face, phases, au_phases, (), blinks, duration)

    @classmethod
    def path(cls, points: Iterable, *, easing: Easing = Easing(), recipes: str = "alkawaz2015",
             poles=DEFAULT_POLES, aus: Iterable[AUSpec] = (), phases: Phases = Phases(),
             au_phases: dict | None = None, blinks: Blinks | None = None, duration=None) -> "Timeline":
        """A path over the domain control map through ``points`` ``(x, y, t_ms)``.

        Parameters
        ----------
        points : iterable of (float, float, number)
            Map points (each coordinate in [-1, 1]) and the times (ms) the face is there, times strictly
            increasing; between two points the face moves along ``easing``; before the first and after the
            last it stays there.
        easing : Easing
        recipes : str
        poles : 4 expression names
            E1 (+y), E2 (-y), E3 (+x), E4 (-x).
        aus : iterable of AUSpec
            Extra AUs, moving with ``phases`` or their ``au_phases``.
        phases, au_phases, blinks, duration
            As for :meth:`expression`.

        Returns
        -------
        Timeline

        Raises
        ------
        stimuli.errors.FACSError
            Fewer than one point, coordinates outside [-1, 1], times not increasing, unknown names.
        """
        pts = []
        for i, p in enumerate(points):
            try:
                x, y, t = p
            except (TypeError, ValueError):
                raise FACSError(f"path point {i + 1}: expected (x, y, t_ms), got {p!r}") from None
            x, y = float(x), float(y)
            if not (-1.0 <= x <= 1.0 and -1.0 <= y <= 1.0):
                raise FACSError(f"path point {i + 1}: x and y must lie in [-1, 1], got {x},{y}")
            t = to_ms(t, f"path point {i + 1}'s time")
            if pts and t <= pts[-1][2]:
                raise FACSError(f"path point {i + 1}: times must increase, got {t} ms after {pts[-1][2]} ms")
            pts.append((x, y, t))
        if not pts:
            raise FACSError("a path needs at least one point X,Y@MS")
        face = FaceSpec(recipes=recipes, aus=tuple(aus), poles=tuple(poles))
        return cls._make("path", face, phases.replace(easing=easing) if easing != phases.easing else phases,
                         au_phases, tuple(pts), blinks, duration)

    @classmethod
    def of_face(cls, face: FaceSpec, phases: Phases = Phases(), delays=()) -> "Timeline":
        """A still face moving like an expression: neutral -> ``face`` (held over the apex) -> neutral.

        An expression, AUs or a morph step unfold along ``phases`` (:meth:`expression`); a map point (or a face
        with none of these, the map's centre) travels from the map's centre, the neutral face, to the point and back (:meth:`path` along :func:`map_path`),
        its extra AUs moving with ``phases``. AUs with a delay start later and all leave the apex together
        (:func:`~stimuli.motion.staggered`). A protocol's dynamic stimuli and the designer's dynamic face
        both move this way, so a saved item moves as the designer showed it.

        Parameters
        ----------
        face : FaceSpec
            The apex face (its still picture).
        phases : Phases
            Rise, apex hold, offset and easing, without a delay.
        delays : iterable of (int, number)
            ``(AU code, ms)`` onset delays of AUs the face has (extra AUs only, for a map point).

        Returns
        -------
        Timeline

        Raises
        ------
        stimuli.errors.FACSError
            As :meth:`expression` and :meth:`path` (an AU delayed that the face does not move).
        """
        delays = tuple(delays)
        main, own = staggered(phases, delays)
        if face.expression is not None or face.morph is not None or (face.map_point is None and face.aus):
            return cls.expression(face, main, au_phases=own)
        # a map point, or the empty face (the map's centre: it stays neutral)
        return cls.path(map_path(face.map_point or (0.0, 0.0), phases, delays), easing=phases.easing,
                        recipes=face.recipes, poles=face.poles, aus=face.aus, phases=main, au_phases=own)

    @classmethod
    def _make(cls, kind, face, phases, au_phases, points, blinks, duration) -> "Timeline":
        if kind == "expression" and face.expression is not None:
            apex = recipe_activations(face.recipes, face.expression.name, face.expression.intensity)
        else:
            apex = ()
        if face.morph is not None:
            for end in (face.morph.a, face.morph.b):
                recipe_activations(face.recipes, end.name, end.intensity)  # checks the names
        if kind == "path":
            for pole in face.poles:
                recipe_activations(face.recipes, pole, 1.0)
        apex = tuple(apex) + tuple(face.aus)
        timed = {}
        for code, p in (au_phases or {}).items():
            if isinstance(code, bool) or not isinstance(code, (int, np.integer)) or int(code) not in AU_TABLE:
                raise UnknownNameError("AU code", code, [str(c) for c in AU_TABLE])
            if not any(a.code == int(code) for a in apex):
                raise FACSError(f"AU{int(code)} has its own timing but is not in the face "
                                f"(its AUs: {', '.join(sorted({str(a.code) for a in apex}, key=int)) or 'none'})")
            if not isinstance(p, Phases):
                raise ValueError(f"the timing of AU{int(code)} must be Phases, got {p!r}")
            timed[int(code)] = p
        if duration is not None:
            duration = to_ms(duration, "duration")
        return cls(kind, face, phases, tuple(sorted(timed.items())), points, blinks, duration)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise UnknownNameError("kind of movement", self.kind, KINDS)
        e = self.face.expression
        apex = recipe_activations(self.face.recipes, e.name, e.intensity) if self.kind == "expression" and e else ()
        object.__setattr__(self, "_apex", tuple(apex) + tuple(self.face.aus))

    # ------------------------------------------------------------------------------------------ sampling

    def _phases_of(self, code: int) -> Phases:
        for c, p in self.au_phases:
            if c == code:
                return p
        return self.phases

    @property
    def end_ms(self) -> Fraction:
        """The clip's length (ms): ``duration`` when given, else when the last movement or listed blink ends."""
        if self.duration is not None:
            return self.duration
        ends = [self.phases.end if (self.kind != "path" or self.face.aus) else Fraction(0)]
        ends += [p.end for _, p in self.au_phases]
        if self.points:
            ends.append(self.points[-1][2])
        if self.blinks is not None:
            ends += [Blinks.phases(t).end for t in self.blinks.times]
        return max(ends)

    def frame_times(self, fps: int) -> list[Fraction]:
        """The frame times ``1000 k / fps`` ms, ``k = 0 .. floor(end_ms * fps / 1000)`` (exact Fractions).

        Parameters
        ----------
        fps : int
            Frames a second, a whole number in :data:`FPS_RANGE`.

        Returns
        -------
        list of Fraction
            Times in ms; the first is 0, the last at or before :attr:`end_ms`.

        Raises
        ------
        ValueError
            An ``fps`` that is not a whole number in :data:`FPS_RANGE` (the message names ``--fps``).
        """
        if isinstance(fps, bool) or not isinstance(fps, (int, np.integer)) or not FPS_RANGE[0] <= fps <= FPS_RANGE[1]:
            raise ValueError(f"--fps must be a whole number of frames a second in {FPS_RANGE[0]}..{FPS_RANGE[1]}, "
                             f"got {fps!r}")
        n = int(self.end_ms * fps // 1000) + 1
        return [Fraction(1000 * k, int(fps)) for k in range(n)]

    def envelope(self, t_ms) -> float:
        """The main envelope at ``t_ms`` (0..1): the expression's weight factor, the morph position."""
        return self.phases.value(t_ms)

    def map_point(self, t_ms) -> tuple[float, float]:
        """The path's map point at ``t_ms`` (``path`` only)."""
        t = Fraction(t_ms)
        pts = self.points
        if t <= pts[0][2]:
            return pts[0][0], pts[0][1]
        for (x0, y0, t0), (x1, y1, t1) in zip(pts, pts[1:]):
            if t <= t1:
                s = self.phases.easing((t - t0) / (t1 - t0))
                return x0 + s * (x1 - x0), y0 + s * (y1 - y0)
        return pts[-1][0], pts[-1][1]

    def blink_weight(self, t_ms, duration_ms=None) -> float:
        """AU45's weight at ``t_ms`` (0..1): the strongest blink envelope then."""
        if self.blinks is None:
            return 0.0
        starts = self.blinks.starts(self.end_ms if duration_ms is None else duration_ms)
        return max((Blinks.phases(s).value(t_ms) for s in starts), default=0.0)

    def _moving(self) -> tuple:
        """The AUs that follow envelopes, at their apex weights: the recipe's and the extra ones."""
        return self._apex if self.kind == "expression" else tuple(self.face.aus)

    def spec_at(self, t_ms) -> FaceSpec:
        """The plain face request at ``t_ms``: what ``facsim render`` would be asked for to draw this frame.

        Expression kind: the recipe's AUs and the extra AUs, each weight times its envelope, as AUs (a morph
        step: the morph at its ``t``, both ends at their intensity times the main envelope); morph
        kind: the morph at the envelope's position; path kind: the path's map point. Extra AUs scaled by their
        envelopes, and AU45 at the blink's weight when a blink is under way, add to each."""
        face = self.face
        moving = self._moving()
        aus = tuple(AUSpec(a.code, a.side, a.weight * self._phases_of(a.code).value(t_ms)) for a in moving)
        blink = self.blink_weight(t_ms)
        if blink > 0:
            aus += (AUSpec(_BLINK, None, blink),)
        if self.kind == "expression":
            m = face.morph
            if m is None:
                return FaceSpec(recipes=face.recipes, aus=aus, poles=face.poles)
            e = self.envelope(t_ms)  # 1.0 over the apex, so the apex is the step's still exactly
            return FaceSpec(recipes=face.recipes, aus=aus, poles=face.poles,
                            morph=Morph(Expression(m.a.name, m.a.intensity * e),
                                        Expression(m.b.name, m.b.intensity * e), m.t))
        if self.kind == "morph":
            m = face.morph
            # the position times the apex's t (exactly t over the apex, the envelope itself for t = 1)
            return FaceSpec(recipes=face.recipes, aus=aus, poles=face.poles,
                            morph=Morph(m.a, m.b, self.envelope(t_ms) * m.t))
        return FaceSpec(recipes=face.recipes, aus=aus, poles=face.poles, map_point=self.map_point(t_ms))

    def face_at(self, t_ms, rig, mapping=None, *, calibration=None) -> ResolvedFace:
        """The resolved face at ``t_ms`` on ``rig``: :func:`~stimuli.face.resolve` of :meth:`spec_at`.

        For the expression kind the expression's weight (which coupled tints follow) is its intensity times
        the main envelope, as a still of that expression at that intensity would have.

        Parameters
        ----------
        t_ms : number
        rig : FaceRig
        mapping : AUMapping, optional
        calibration : stimuli.identity.calibration.Calibration, optional

        Returns
        -------
        ResolvedFace

        Raises
        ------
        stimuli.errors.FACSError
            An AU the rig cannot show.
        """
        face = resolve(self.spec_at(t_ms), rig, mapping, calibration=calibration)
        if self.blinks is not None and not any(a.code == _BLINK for a in self._moving()):
            # the mapping's AU45 note says a still shows only the closed phase; a clip shows the whole blink
            face.warnings = [w for w in face.warnings if not w.startswith("AU45 ")]
        e, m = self.face.expression, self.face.morph
        if self.kind == "expression" and e is not None:
            face.expression_weights = {e.name: float(e.intensity) * self.envelope(t_ms), **face.expression_weights}
        if self.kind == "expression" and m is not None:
            # the ends' weights grow with the envelope (a coupled tint follows them), named as the still names them
            env = self.envelope(t_ms)
            face.expression_weights = {k: v for k, v in face.expression_weights.items() if not k.startswith("morph:")}
            face.expression_weights.update({f"morph:{m.a.token()}": (1.0 - float(m.t)) * env,
                                            f"morph:{m.b.token()}": float(m.t) * env})
        return face

    def shape_weights(self, t_ms, rig, mapping=None, *, calibration=None) -> np.ndarray:
        """The rig's shape weights at ``t_ms`` (:meth:`face_at`'s).

        Parameters
        ----------
        t_ms : number
        rig : FaceRig
        mapping : AUMapping, optional
        calibration : stimuli.identity.calibration.Calibration, optional

        Returns
        -------
        (K,) float32
            Over ``rig.target_names``, each in 0..1.

        Raises
        ------
        stimuli.errors.FACSError
            An AU the rig cannot show.
        """
        return self.face_at(t_ms, rig, mapping, calibration=calibration).shape_weights

    def frames(self, fps: int, rig, mapping=None, *, calibration=None) -> Iterator[Frame]:
        """The frames at ``fps``, one at a time (:meth:`frame_times`, :meth:`face_at`)."""
        for k, t in enumerate(self.frame_times(fps)):
            yield Frame(k, t, self.face_at(t, rig, mapping, calibration=calibration))

    def record(self, fps: int | None = None) -> dict:
        """JSON-ready: the kind, the apex face, every envelope, the path, the blinks (with their start times)
        and the length; with ``fps`` also the frame count."""
        out = {"kind": self.kind, "face": self.face.as_dict(), "phases": self.phases.as_dict(),
               "au_phases": {f"AU{c}": p.as_dict() for c, p in self.au_phases},
               "points": [[x, y, float(t)] for x, y, t in self.points],
               "end_ms": float(self.end_ms), "duration_ms": None if self.duration is None else float(self.duration)}
        if self.kind == "morph" and self.face.morph.t == 1.0:  # the rise reaches b: the ends say it all
            out["face"]["morph"] = out["face"]["morph"][:2]
        if self.blinks is not None:
            out["blinks"] = {**self.blinks.as_dict(), "starts_ms": [float(s) for s in self.blinks.starts(self.end_ms)]}
        if fps is not None:
            out["fps"] = int(fps)
            out["frames"] = len(self.frame_times(fps))
        return out
