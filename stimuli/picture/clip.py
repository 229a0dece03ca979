"""Where a timeline becomes a clip: every frame drawn as ``facsim render`` draws a picture, encoded as it comes.

:func:`render_clip` checks the output and the options, samples the :class:`~stimuli.motion.Timeline` at
``t_k = k / fps`` exactly, resolves each frame's face (the record of every frame's time and weights is made
once the first frame is drawn, before it is encoded, so the container's tags can hold it and its render
settings are this clip's), then draws the frames with one
:class:`~stimuli.render.renderer.FaceRenderer` (one GL context) through :func:`~stimuli.picture.image.render_pixels`,
the function ``facsim render`` uses, and hands each to a :class:`~stimuli.output.clips.ClipWriter`. Bad input
fails before any rendering; a failure leaves no file.
"""

from __future__ import annotations

from pathlib import Path

from ..motion import Timeline
from ..output.clips import ClipWriter, check_clip_path
from ..output.images import jsonable
from ..render.renderer import FaceRenderer
from ..rig.facerig import FaceRig
from .image import picture_record, render_pixels
from .look import resolve_look
from .options import RenderOptions

__all__ = ["render_clip", "clip_record"]


def clip_record(timeline: Timeline, fps: int, rig: FaceRig, options: RenderOptions, renderer: FaceRenderer, *,
                calibration=None) -> dict:
    """The parameter record of a clip: software, render settings and rig as for a picture, the timeline, and
    every frame's index, exact time, AUs, shape weights, expression weights, head pose (and, with tints, the
    tints' strengths then).

    Parameters
    ----------
    timeline : Timeline
    fps : int
    rig : FaceRig
    options : RenderOptions
    renderer : FaceRenderer
        Its settings are recorded; its context calibrates the skin when tints are coupled.
    calibration : stimuli.identity.calibration.Calibration, optional

    Returns
    -------
    dict
        JSON-ready.
    """
    frames, warnings = [], set()
    for frame in timeline.frames(fps, rig, calibration=calibration):
        row = frame.record(rig.target_names)
        if options.tints:
            row["tints"] = resolve_look(options.skin, tuple(options.tints), rig, frame.face,
                                        ctx=renderer.ctx).record.get("tints")
        warnings.update(frame.face.warnings)
        frames.append(row)
    first = timeline.face_at(0, rig, calibration=calibration)
    record = picture_record(first, renderer, options)
    del record["face"]
    record["colour"] = resolve_look(options.skin, tuple(options.tints), rig, first, ctx=renderer.ctx).record
    record["timeline"] = timeline.record(fps)
    record["warnings"] = sorted(warnings)
    record["frames"] = frames
    return jsonable(record)


def render_clip(timeline: Timeline, output: "str | Path", options: RenderOptions = RenderOptions(), *,
                fps: int = 30, rig: FaceRig | None = None, calibration=None,
                renderer: FaceRenderer | None = None, sidecar: bool = True) -> dict:
    """Render ``timeline`` at ``fps`` to ``output`` (``.webm``, ``.mp4``, ``.mkv``, ``.apng``, ``.gif`` or a
    folder of PNG frames; see :mod:`stimuli.output.clips`), with its record in the sidecar and the tags.

    Parameters
    ----------
    timeline : Timeline
    output : path
    options : RenderOptions
        Every ``facsim render`` option (``dtype`` must be ``uint8``: clips hold 8-bit sRGB).
    fps : int
        Frames a second (:data:`~stimuli.motion.FPS_RANGE`).
    rig : FaceRig, optional
        Default: ``renderer``'s, else the packaged head.
    calibration : stimuli.identity.calibration.Calibration, optional
        An identity's intensity calibration, applied to every frame.
    renderer : FaceRenderer, optional
        Reuse one GL context (its size, samples and background win).
    sidecar : bool
        Write the record beside a clip file (``OUTPUT.json``); a frame folder always holds it.

    Returns
    -------
    dict
        The record written.

    Raises
    ------
    stimuli.errors.FacsimError, ValueError
        Bad options, fps, timeline or output (before any rendering), or a failed write (nothing left).
    """
    options.validate()
    if options.dtype != "uint8":
        raise ValueError(f"--dtype: clips hold 8-bit sRGB samples (uint8), got {options.dtype!r}")
    timeline.frame_times(fps)  # checks fps
    transparent = options.background[3] == 0.0
    alpha = transparent or options.mask
    path = check_clip_path(output, alpha=alpha)
    rig = rig or (renderer.rig if renderer else FaceRig.default())
    own = renderer is None
    r = renderer or FaceRenderer(rig, size=options.size, samples=options.samples, view=options.view,
                                 light=options.light, background=options.background)
    try:
        frames = timeline.frames(fps, rig, calibration=calibration)
        # the first frame is drawn before the record is made: the record's render settings (the appearance
        # the skin was calibrated to, the wrinkle weights) are then this clip's, never those a reused
        # renderer was left with by an earlier picture, so the same clip has the same record and bytes
        first, _ = render_pixels(next(frames).face, options, r)
        record = clip_record(timeline, fps, rig, options, r, calibration=calibration)
        with ClipWriter(path, fps, (r.size, r.size), alpha=alpha) as writer:
            for i, row in enumerate(record["frames"]):
                img = first if i == 0 else render_pixels(next(frames).face, options, r)[0]
                writer.write(img, premultiplied=transparent, clip_metadata=record,
                             record={**{k: v for k, v in record.items() if k != "frames"}, "frame": row})
            writer.finish(record, sidecar=sidecar)
    finally:
        if own:
            r.close()
    return record
