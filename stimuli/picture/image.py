"""Where a face becomes an image file (or a mesh file), with its full provenance embedded.

:func:`render_image` checks the output path, resolves the face if it is only a request (:mod:`stimuli.face`),
resolves its look (:mod:`stimuli.picture.look`: calibrated skin and tints), renders it
(:class:`~stimuli.render.renderer.FaceRenderer`), applies the optional oval mask and writes the file with
OpenImageIO, the whole parameter record embedded (and optionally in a JSON sidecar). Bad input fails before
any rendering, and a failed write leaves no partial file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..blend.interpolation import blend, vertex_normals
from ..face import FaceSpec, ResolvedFace, resolve
from ..output.images import check_output_path, jsonable, write_image
from ..output.mesh_export import check_mesh_path, export_mesh
from ..render.renderer import FaceRenderer
from ..rig.facerig import FaceRig
from ..versions import software_versions
from .look import Look, resolve_look
from .mask import apply_mask, face_oval
from .options import RenderOptions
from .wrinkles import face_wrinkles, rig_age_years

__all__ = ["render_image", "render_pixels", "render_preview_pixels", "picture_record", "export_face_mesh"]


def render_image(face: "FaceSpec | ResolvedFace", output: "str | Path", options: RenderOptions = RenderOptions(), *,
                 rig: FaceRig | None = None, sidecar: bool = False, renderer: FaceRenderer | None = None) -> dict:
    """Render a face to ``output`` (.png, .tif, .exr).

    Parameters
    ----------
    face : FaceSpec or ResolvedFace
        A request (resolved here, on ``rig``) or a face resolved already (its shape weights are drawn as they
        are).
    output : path
    options : RenderOptions
    rig : FaceRig, optional
        The rig to draw (default: ``renderer``'s, else the packaged head).
    sidecar : bool
        Also write the record as ``OUTPUT.json``.
    renderer : FaceRenderer, optional
        Reuse one GL context over many images (its size, samples and background win).

    Returns
    -------
    dict
        The metadata record written with the image.

    Raises
    ------
    stimuli.errors.FacsimError, ValueError
        Bad options, a face that cannot be made or an output that cannot be written (before any rendering).
    """
    options.validate()
    path = check_output_path(output, options.dtype, sidecar=sidecar)
    rig = rig or (renderer.rig if renderer else FaceRig.default())
    if isinstance(face, FaceSpec):
        face = resolve(face, rig)
    own = renderer is None
    r = renderer or FaceRenderer(rig, size=options.size, samples=options.samples, view=options.view,
                                 light=options.light, background=options.background)
    try:
        img, look = render_pixels(face, options, r, measure=True)
        face.warnings = sorted(set(face.warnings) | set(look.warnings))
        record = picture_record(face, r, options)
        record["colour"] = {**look.record, "measured": r.last_measurement.as_dict()}
        record = jsonable(record)
        transparent = r.background[3] == 0.0
        write_image(path, img, dtype=options.dtype, alpha=transparent or options.mask, premultiplied=transparent,
                    metadata=record, sidecar=sidecar)
    finally:
        if own:
            r.close()
    return record


def _apply_look(face: ResolvedFace, options: RenderOptions, renderer: FaceRenderer) -> Look:
    look = resolve_look(options.skin, tuple(options.tints), renderer.rig, face, ctx=renderer.ctx)
    renderer.set_appearance(look.appearance)
    renderer.set_tints(look.tints)
    renderer.set_wrinkles(face_wrinkles(face, renderer.rig))
    return look


def render_pixels(face: ResolvedFace, options: RenderOptions, renderer: FaceRenderer, *, measure: bool = False):
    """The picture of a resolved face as ``render_image`` makes it, before encoding: ``(img, look)`` with
    ``img`` the ``(size, size, 4)`` float32 linear RGBA frame (masked when ``options.mask``) and ``look`` the
    resolved skin and tints. The designer draws its frames with this too, so what it shows is what
    ``facsim render`` writes.

    Parameters
    ----------
    face : ResolvedFace
    options : RenderOptions
        The view, light, mask, skin and tints are read from it (size, samples and background are the
        renderer's).
    renderer : FaceRenderer
        Draws the frame; its appearance, tints and wrinkles are set to the face's look.
    measure : bool
        Also measure the colour per region into ``renderer.last_measurement``.

    Returns
    -------
    img : numpy.ndarray
        ``(size, size, 4) float32`` linear RGBA, top row first.
    look : stimuli.picture.look.Look
        The resolved skin and tints (with their record and warnings).

    Raises
    ------
    stimuli.errors.ColourError, stimuli.picture.look.CalibrationError
        A skin or tint that cannot be read or reached.
    stimuli.errors.RenderError
        The renderer has been closed, or GL reported an error.
    """
    look = _apply_look(face, options, renderer)
    img = renderer.render(face.shape_weights, view=options.view, light=options.light, pose=face.head_pose,
                          measure=measure)
    if options.mask:
        model = renderer.model_matrix(options.view, face.head_pose)
        img = apply_mask(img, renderer.background, face_oval(renderer.rig, renderer.camera, model))
    return img, look


def render_preview_pixels(face: ResolvedFace, options: RenderOptions, renderer: FaceRenderer) -> np.ndarray:
    """A quick look at the picture :func:`render_pixels` makes (no mask): ``(size, size, 4)`` sRGB uint8 from
    :meth:`FaceRenderer.render_preview` (no multisampling; for interactive use, never for stimuli)."""
    _apply_look(face, options, renderer)
    return renderer.render_preview(face.shape_weights, view=options.view, light=options.light, pose=face.head_pose)


def picture_record(face: ResolvedFace, r: FaceRenderer, options: RenderOptions) -> dict:
    """The parameter record of a picture: software, the resolved face, the render settings (with the wrinkle
    weights drawn and the age they assume) and the rig."""
    rig = r.rig
    render = r.parameters()
    render["wrinkles"] = {**render["wrinkles"], "age_years": round(rig_age_years(rig), 3)}
    return {
        "software": f"facsim {software_versions()['facsim']}",
        "versions": software_versions(),
        "face": face.record(rig.target_names),
        "render": {**render, "view": options.view, "light": options.light, "mask": options.mask,
                   **({"mask_oval": face_oval(rig, r.camera, r.model_matrix(options.view, face.head_pose)).as_dict()}
                      if options.mask else {}),
                   "dtype": options.dtype, "skin": options.skin, "tints": list(options.tints),
                   "model_matrix": r.model_matrix(options.view, face.head_pose).tolist()},
        "rig": {"version": rig.version, "source": Path(rig.source).name,
                "provenance": {k: rig.provenance.get(k) for k in ("builder", "build_script_version", "wheels", "licence")}},
    }


def export_face_mesh(face: "FaceSpec | ResolvedFace", output: "str | Path", *, rig: FaceRig | None = None) -> dict:
    """Write the blended mesh of a face (a request or resolved already) as .obj, .ply or .glb with its
    parameter record; returns the record.

    Parameters
    ----------
    face : FaceSpec or ResolvedFace
        A request (resolved here, on ``rig``) or a face resolved already.
    output : path
        The mesh file; its suffix (``.obj``, ``.ply``, ``.glb``) picks the format.
    rig : FaceRig, optional
        The rig to blend (default the packaged head).

    Returns
    -------
    dict
        The parameter record written with the mesh (software versions, the resolved face, the rig version).

    Raises
    ------
    stimuli.errors.OutputError
        An output path that cannot be written or has an unknown suffix (checked before anything else).
    stimuli.errors.FACSError
        A request that cannot be resolved on ``rig``.
    """
    path = check_mesh_path(output)
    rig = rig or FaceRig.default()
    if isinstance(face, FaceSpec):
        face = resolve(face, rig)
    v = blend(rig, face.shape_weights)
    record = jsonable({"software": f"facsim {software_versions()['facsim']}", "versions": software_versions(),
                       "face": face.record(rig.target_names), "rig": {"version": rig.version}})
    export_mesh(path, v, rig.triangles, normals=vertex_normals(v, rig.triangles), metadata=record)
    return record
