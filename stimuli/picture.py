"""Where a face request becomes an image file (or a mesh file), with its full provenance embedded.

:func:`render_image` checks the output path, resolves the face (:mod:`stimuli.face`), renders it
(:class:`~stimuli.render.renderer.FaceRenderer`), applies the optional oval mask and writes the file with
OpenImageIO, the whole parameter record embedded (and optionally in a JSON sidecar). Bad input fails before
any rendering, and a failed write leaves no partial file.
"""

from __future__ import annotations

import platform
from dataclasses import dataclass
from importlib import metadata as _md
from pathlib import Path

import moderngl
import numpy as np

from .blend.interpolation import blend, vertex_normals
from .appearance import resolve_look
from .face import FaceSpec, ResolvedFace, resolve
from .output.images import check_output_path, jsonable, write_image
from .output.mesh_export import check_mesh_path, export_mesh
from .render.camera import view_yaw
from .render.lights import get_light
from .render.renderer import FaceRenderer
from .rig.facerig import FaceRig

__all__ = ["RenderOptions", "render_image", "render_pixels", "render_preview_pixels", "export_face_mesh", "software_versions", "oval_mask", "apply_mask"]


def software_versions() -> dict:
    """Versions of facsim and the libraries that shape a picture."""
    def v(name):
        try:
            return _md.version(name)
        except _md.PackageNotFoundError:
            return "not installed"

    return {"facsim": v("facsim"), "moderngl": moderngl.__version__, "numpy": np.__version__,
            "OpenImageIO": v("OpenImageIO"), "python": platform.python_version()}


@dataclass(frozen=True)
class RenderOptions:
    """How to picture a face: image size (px), MSAA samples, view, light preset, linear RGBA background
    (alpha 0 = transparent), an oval mask, the stored sample type (``uint8``, ``uint16``, ``float``), the skin
    (``preset:NAME``, ``L=..,a=..,b=..`` or ``melanin=..,haemoglobin=..``; None = the default preset) and
    regional tints (strings of :mod:`stimuli.colour.specs`, at most four)."""

    size: int = 512
    samples: int = 4
    view: str = "frontal"
    light: str = "neutral"
    background: tuple = (0.5, 0.5, 0.5, 1.0)
    mask: bool = False
    dtype: str = "uint8"
    skin: str | None = None
    tints: tuple = ()

    def validate(self) -> None:
        from .colour.specs import parse_skin, parse_tint
        from .render.renderer import MAX_TINTS

        view_yaw(self.view)
        get_light(self.light)
        if self.skin is not None:
            parse_skin(self.skin)
        if len(self.tints) > MAX_TINTS:
            raise ValueError(f"at most {MAX_TINTS} tints per picture, got {len(self.tints)}")
        for t in self.tints:
            parse_tint(t)
        if self.dtype not in ("uint8", "uint16", "float"):
            raise ValueError(f"dtype must be uint8, uint16 or float, got {self.dtype!r}")
        if not (isinstance(self.size, int) and 16 <= self.size <= 8192):
            raise ValueError(f"size must be an integer in 16..8192, got {self.size!r}")


def oval_mask(size: int, width: float = 0.62, height: float = 0.86, centre_y: float = 0.47) -> np.ndarray:
    """``(size, size) float32`` coverage of an upright ellipse (fractions of the frame), antialiased over ~1 px."""
    c = (np.arange(size, dtype=np.float32) + 0.5) / size
    yy, xx = np.meshgrid(c, c, indexing="ij")
    r = np.sqrt(((xx - 0.5) / (width / 2)) ** 2 + ((yy - centre_y) / (height / 2)) ** 2)
    px = 1.0 / (size * min(width, height) / 2)
    return np.clip((1.0 - r) / px + 0.5, 0.0, 1.0).astype(np.float32)


def apply_mask(rgba: np.ndarray, background) -> np.ndarray:
    """Composite a linear float RGBA image over ``background`` outside the oval mask."""
    m = oval_mask(rgba.shape[0])[..., None]
    bg = np.asarray(background, np.float32).reshape(1, 1, 4)
    return (rgba * m + bg * (1.0 - m)).astype(np.float32)


def render_image(spec: FaceSpec, output: "str | Path", options: RenderOptions = RenderOptions(), *,
                 rig: FaceRig | None = None, sidecar: bool = False, renderer: FaceRenderer | None = None) -> dict:
    """Render ``spec`` to ``output`` (.png, .tif, .exr); returns the metadata record written with it.

    Pass a ``renderer`` to reuse one GL context over many images (its size, samples and background win).
    """
    options.validate()
    path = check_output_path(output, options.dtype, sidecar=sidecar)
    rig = rig or (renderer.rig if renderer else FaceRig.default())
    face = resolve(spec, rig)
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


def _apply_look(face: ResolvedFace, options: RenderOptions, renderer: FaceRenderer):
    look = resolve_look(options.skin, tuple(options.tints), renderer.rig, face)
    renderer.set_appearance(look.appearance)
    renderer.set_tints(look.tints)
    return look


def render_pixels(face: ResolvedFace, options: RenderOptions, renderer: FaceRenderer, *, measure: bool = False):
    """The picture of a resolved face as ``render_image`` makes it, before encoding: ``(img, look)`` with
    ``img`` the ``(size, size, 4)`` float32 linear RGBA frame (masked when ``options.mask``) and ``look`` the
    resolved skin and tints. The designer draws its frames with this too, so what it shows is what
    ``facsim render`` writes."""
    look = _apply_look(face, options, renderer)
    img = renderer.render(face.shape_weights, view=options.view, light=options.light, pose=face.head_pose,
                          measure=measure)
    if options.mask:
        img = apply_mask(img, renderer.background)
    return img, look


def render_preview_pixels(face: ResolvedFace, options: RenderOptions, renderer: FaceRenderer) -> np.ndarray:
    """A quick look at the picture :func:`render_pixels` makes (no mask): ``(size, size, 4)`` sRGB uint8 from
    :meth:`FaceRenderer.render_preview` (no multisampling; for interactive use, never for stimuli)."""
    _apply_look(face, options, renderer)
    return renderer.render_preview(face.shape_weights, view=options.view, light=options.light, pose=face.head_pose)


def picture_record(face: ResolvedFace, r: FaceRenderer, options: RenderOptions) -> dict:
    rig = r.rig
    return {
        "software": f"facsim {software_versions()['facsim']}",
        "versions": software_versions(),
        "face": face.record(rig.target_names),
        "render": {**r.parameters(), "view": options.view, "light": options.light, "mask": options.mask,
                   "dtype": options.dtype, "skin": options.skin, "tints": list(options.tints),
                   "model_matrix": r.model_matrix(options.view, face.head_pose).tolist()},
        "rig": {"version": rig.version, "source": Path(rig.source).name,
                "provenance": {k: rig.provenance.get(k) for k in ("builder", "build_script_version", "wheels", "licence")}},
    }


def export_face_mesh(spec: FaceSpec, output: "str | Path", *, rig: FaceRig | None = None) -> dict:
    """Write the blended mesh of ``spec`` (.obj, .ply, .glb) with its parameter record."""
    path = check_mesh_path(output)
    rig = rig or FaceRig.default()
    face = resolve(spec, rig)
    v = blend(rig, face.shape_weights)
    record = jsonable({"software": f"facsim {software_versions()['facsim']}", "versions": software_versions(),
                       "face": face.record(rig.target_names), "rig": {"version": rig.version}})
    export_mesh(path, v, rig.triangles, normals=vertex_normals(v, rig.triangles), metadata=record)
    return record
