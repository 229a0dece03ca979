"""Where shapes become pixels: :class:`FaceRenderer`, an offscreen moderngl renderer of a :class:`FaceRig`.

A renderer owns one GL context (or borrows one), a shader program, static and per-frame vertex buffers (one
vertex per distinct rig vertex and UV), the rig's expression-wrinkle map (:mod:`stimuli.rig.wrinkle_maps`;
weights from :meth:`FaceRenderer.set_wrinkles`) and a multisampled float framebuffer. It is a context
manager; :meth:`FaceRenderer.close` releases every GL object in reverse order of creation and runs
``ctx.gc()``.

A frame draws the opaque triangles, then the lash cards blended over them, farthest first (their strands are
procedural: ``shaders/parts.glsl``); the eyes are shaded from where the lids lie over them in that frame
(:mod:`stimuli.render.parts`).

Images come back as ``(size, size, 4)`` arrays, top row first: linear-light float32 RGBA by default, or
sRGB-encoded ``uint8``/``uint16`` (encoded once, at output).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import moderngl
import numpy as np

from ..blend.interpolation import blend, vertex_normals
from ..errors import RenderError, UnknownNameError
from ..facs.wrinkles import load_wrinkles
from ..output.colour_encoding import encode
from ..rig.features import brow_shape, lip_shape
from ..rig.uv_vertices import split_at_uv_seams
from ..rig.wrinkle_maps import wrinkle_maps_for
from .appearance import SURFACES, Appearance
from .camera import Camera, frame_camera, view_yaw
from .frame import MAX_TINTS, check_background, check_size
from .context import check_gl, create_context
from .lights import Light, get_light
from .measure import MEASURED_REGIONS, measure_regions
from .parts import DrawOrder, EyeOpenings, card_coordinates, material_codes

__all__ = ["FaceRenderer", "MAX_TINTS"]


def _shader(name: str) -> str:
    return (resources.files("stimuli.render") / "shaders" / name).read_text(encoding="utf-8")


def _program(ctx, fragment: str, region_pass: bool = False, defines: tuple[str, ...] = ()):
    """Vertex stage face.vert.glsl and a fragment stage with surface.glsl prepended, then (for the colour pass)
    skin.glsl, then parts.glsl (``defines``: names #defined in both stages; with MEASURE_TINT the vertex stage
    shades too, so it gets surface.glsl as well)."""
    names = (("REGION_PASS",) if region_pass else ()) + tuple(defines)
    head = "#version 330 core\n" + "".join(f"#define {d}\n" for d in names)
    vertex = (_shader("surface.glsl") if "MEASURE_TINT" in defines else "") + _shader("face.vert.glsl")
    library = _shader("surface.glsl") + ("" if region_pass else _shader("skin.glsl")) + _shader("parts.glsl")
    return ctx.program(vertex_shader=head + vertex, fragment_shader=head + library + _shader(fragment))


MAX_FOLDS = 16  # face.vert.glsl's fold weight arrays (entry 0: no fold)
WRINKLE_TEXTURE_UNIT = 0

_GL_SRGB8_ALPHA8 = 0x8C43
_GL_FRAMEBUFFER_SRGB = 0x8DB9
# the preview's copy pass: one triangle over the frame, each pixel fetched as it is
_COPY_VERTEX = """#version 330 core
void main() { gl_Position = vec4(vec2(gl_VertexID == 1, gl_VertexID == 2) * 4.0 - 1.0, 0.0, 1.0); }
"""
_COPY_FRAGMENT = """#version 330 core
uniform sampler2D u_frame;
out vec4 f_color;
void main() { f_color = texelFetch(u_frame, ivec2(gl_FragCoord.xy), 0); }
"""


class FaceRenderer:
    """Offscreen renderer of one rig at one image size.

    Parameters
    ----------
    rig : FaceRig
    size : int
        Image width and height in pixels (:data:`~stimuli.render.frame.SIZE_RANGE`).
    samples : int
        MSAA samples (0 or 1 = off; capped at what the driver allows, recorded in :attr:`samples`).
    view, light : str
        Default view (:data:`~stimuli.render.camera.VIEWS`) and light preset (:data:`~stimuli.render.lights.LIGHTS`).
    background : (4,) floats in 0..1, linear RGBA; alpha 0 gives a transparent background.
    appearance : Appearance
        The surface colours (default: :class:`Appearance`'s plain, uncalibrated defaults; pictures set
        calibrated ones through :meth:`set_appearance`). Expression wrinkles start at weight 0 (pictures set
        the face's through :meth:`set_wrinkles`).
    ctx : moderngl.Context, optional
        Borrow a context (it is not released on close); by default the renderer creates its own on EGL.

    Raises
    ------
    ValueError
        ``size`` not a whole number in :data:`~stimuli.render.frame.SIZE_RANGE`, or a ``background`` that is
        not 3 or 4 numbers in 0..1 with alpha 0 or 1.
    stimuli.errors.UnknownNameError
        An unknown ``view`` or ``light`` (the message lists the valid ones).
    stimuli.errors.EGLUnavailableError
        No usable EGL/OpenGL (the message names the packages to install).
    stimuli.errors.RenderError
        The GL objects could not be built.

    Examples
    --------
    >>> from stimuli import FaceRig
    >>> rig = FaceRig.default()
    >>> with FaceRenderer(rig, size=64) as r:
    ...     img = r.render(np.zeros(rig.n_targets))
    >>> img.shape, img.dtype
    ((64, 64, 4), dtype('float32'))
    """

    def __init__(self, rig, size: int = 512, samples: int = 4, view: str = "frontal", light: str = "neutral",
                 background=(0.5, 0.5, 0.5, 1.0), appearance: Appearance = Appearance(), ctx=None):
        self._objects: list = []
        self.ctx = None
        check_size(size)
        self.rig, self.size = rig, int(size)
        self.view_name = view
        view_yaw(view)  # validate early
        self.light = get_light(light)
        self.background = check_background(background)
        self.appearance = appearance
        self.tints: tuple = ()
        self._preview = None
        self.camera: Camera = frame_camera(rig.landmarks)
        self._owns_ctx = ctx is None
        self.ctx = ctx or create_context()
        try:
            with self.ctx:  # several renderers (contexts) may live in one thread: make ours current
                self.samples = int(min(max(samples, 0), self.ctx.max_samples)) if samples > 1 else 0
                self._build()
        except Exception:
            self.close()
            raise

    # ------------------------------------------------------------------ GL set-up
    def _keep(self, obj):
        self._objects.append(obj)
        return obj

    def _build(self) -> None:
        ctx, rig, n = self.ctx, self.rig, self.rig.n_vertices
        self.prog = self._keep(_program(ctx, "face.frag.glsl"))
        self.part_progs: dict = {}  # the parts' programs by draw range, below
        self.part_vaos: dict = {}
        self.region_prog = self.region_lean = None  # built on the first measured frame
        self._parts = None  # the part pass, built on its first use
        # one render vertex per distinct (rig vertex, UV): per-rig-vertex arrays are gathered onto them
        self._gather, triangles, uv = split_at_uv_seams(rig.triangles, rig.uv_corners)
        g, nr = self._gather, len(self._gather)
        inner = rig.region("lips_inner") if "lips_inner" in rig.region_names else np.zeros(n, np.float32)
        lid = rig.region("upper_lids") if "upper_lids" in rig.region_names else np.zeros(n, np.float32)
        # eyes, teeth, tongue and lashes are separate meshes, so their material is flat per vertex; the mouth
        # cavity is part of the skin surface and blends into it smoothly
        flat, cavity = material_codes(rig)
        self.wrinkle_maps = wrinkle_maps_for(rig)
        owners = (self.wrinkle_maps.owners if self.wrinkle_maps is not None else np.zeros((n, 4), np.uint8))
        static = np.column_stack([rig.neutral, flat, inner, cavity, lid, owners, _skin_regions(rig)])[g]
        static = np.column_stack([static[:, :7], uv, static[:, 7:]]).astype(np.float32)
        self.vbo_dynamic = self._keep(ctx.buffer(reserve=nr * 6 * 4, dynamic=True))
        self.vbo_static = self._keep(ctx.buffer(static.tobytes()))
        self.vbo_tint = self._keep(ctx.buffer(reserve=nr * 4 * 4))
        self.vbo_tint.clear()
        self.vbo_card = self._keep(ctx.buffer(np.ascontiguousarray(card_coordinates(rig)[g], np.float32).tobytes()))
        # the skin's triangles, then the other parts' (each in an order that reuses shaded vertices: the same
        # pixels, less vertex work), then the lashes, re-sorted farthest first in every frame
        self.order = DrawOrder(rig, triangles)
        self.ibo = self._keep(ctx.buffer(self.order.triangles.tobytes()))
        self.openings = EyeOpenings(rig)
        self._layout = [(self.vbo_dynamic, "3f 3f", "in_pos", "in_normal"),
                        (self.vbo_static, "3f 1f 1f 1f 1f 2f 4f 2f", "in_rest", "in_material", "in_inner",
                         "in_cavity", "in_lid", "in_uv", "in_owner", "in_skin"),
                        (self.vbo_tint, "4f", "in_tint"), (self.vbo_card, "2f", "in_card")]
        # (each compile reads only some of the attributes; the compiler drops the others)
        self.vao = self._keep(ctx.vertex_array(self.prog, self._layout, index_buffer=self.ibo, index_element_size=4,
                                               skip_errors=True))
        # the parts' programs, one per range of the draw order (each shades only its own parts)
        for part in ("eyes", "mouth", "lashes"):
            prog = self._keep(_program(ctx, "face.frag.glsl", defines=("PARTS", part.upper())))
            self.part_progs[part] = prog
            self.part_vaos[part] = self._keep(ctx.vertex_array(prog, self._layout, index_buffer=self.ibo,
                                                               index_element_size=4, skip_errors=True))
        self._build_wrinkle_map()
        s = self.size
        self.color_rb = self._keep(ctx.renderbuffer((s, s), components=4, dtype="f4", samples=self.samples))
        self.depth_rb = self._keep(ctx.depth_renderbuffer((s, s), samples=self.samples))
        self.fbo = self._keep(ctx.framebuffer(color_attachments=[self.color_rb], depth_attachment=self.depth_rb))
        if self.samples:
            self.resolve_rb = self._keep(ctx.renderbuffer((s, s), components=4, dtype="f4"))
            self.resolve_fbo = self._keep(ctx.framebuffer(color_attachments=[self.resolve_rb]))
        else:
            self.resolve_fbo = self.fbo
        self._lip_pair = _inner_lip_pair(rig)
        self._set_static_uniforms()
        check_gl(ctx, "renderer set-up")

    def _build_wrinkle_map(self) -> None:
        maps, ctx = self.wrinkle_maps, self.ctx
        if maps is None:  # a flat 1x1 map: every fold weight stays 0
            self.wrinkle_tex = self._keep(ctx.texture((1, 1), 4, bytes([128] * 4)))
            crop = (0.0, 0.0, 1.0, 1.0)
        else:
            if len(maps.geometry_names) + 1 > MAX_FOLDS:
                raise RenderError(f"{maps.source}: {len(maps.geometry_names)} folds, the shader takes "
                                  f"{MAX_FOLDS - 1}")
            h, w, _ = maps.heights.shape
            self.wrinkle_tex = self._keep(ctx.texture((w, h), 4, np.ascontiguousarray(maps.heights).tobytes()))
            self.wrinkle_tex.build_mipmaps()
            crop = maps.crop()
        self.wrinkle_tex.repeat_x = self.wrinkle_tex.repeat_y = False
        self.wrinkle_tex.filter = (moderngl.LINEAR_MIPMAP_NEAREST if maps is not None else moderngl.NEAREST,
                                   moderngl.LINEAR if maps is not None else moderngl.NEAREST)
        self._uniform("u_wrinkle_map", WRINKLE_TEXTURE_UNIT)
        self._uniform("u_wrinkle_crop", crop)
        self.wrinkles: dict = {}
        self._write_fold_weights()

    def set_wrinkles(self, weights: dict | None = None) -> None:
        """Expression-wrinkle weights, ``{fold: (left, right)}`` with each 0..1 (the folds of
        :func:`stimuli.facs.wrinkles.load_wrinkles`; :meth:`~stimuli.facs.wrinkles.WrinkleSet.weights` makes
        them from AU weights). Folds not named have weight 0; ``None`` or ``{}`` removes every wrinkle. A rig
        without wrinkle maps (:func:`~stimuli.rig.wrinkle_maps.wrinkle_maps_for`) accepts the weights, records
        them and draws none (:meth:`parameters` says so)."""
        folds = load_wrinkles()
        clean = {}
        for name, pair in (weights or {}).items():
            if name not in folds.folds:
                raise UnknownNameError("wrinkle fold", name, folds.names)
            try:
                left, right = (float(x) for x in pair)
            except (TypeError, ValueError):
                raise ValueError(f"wrinkle fold {name!r}: weights must be a (left, right) pair, got {pair!r}") from None
            if not (0.0 <= left <= 1.0 and 0.0 <= right <= 1.0):
                raise ValueError(f"wrinkle fold {name!r}: weights must lie in 0..1, got {pair!r}")
            clean[name] = (left, right)
        self.wrinkles = clean
        with self.ctx:
            self._write_fold_weights()

    def _write_fold_weights(self) -> None:
        left = np.zeros(MAX_FOLDS, np.float32)
        right = np.zeros(MAX_FOLDS, np.float32)
        if self.wrinkle_maps is not None and self.wrinkles:
            lw, rw = self.wrinkle_maps.vertex_weights(self.wrinkles, load_wrinkles())
            left[:len(lw)], right[:len(rw)] = lw, rw
        self._uniform("u_fold_l", data=left.tobytes())
        self._uniform("u_fold_r", data=right.tobytes())

    def wrinkle_record(self) -> dict:
        """What the wrinkles of the next frame are: the maps' version (or why there are none) and the non-zero
        fold weights ``{fold: [left, right]}``."""
        maps = self.wrinkle_maps
        out = {"maps": None if maps is None else {"version": maps.version, "source": Path(maps.source).name},
               "weights": {k: [round(v[0], 6), round(v[1], 6)] for k, v in self.wrinkles.items() if any(v)}}
        if maps is None:
            out["note"] = "this rig has no wrinkle maps (not the hm08 head): drawn without expression wrinkles"
        return out

    def _programs(self):
        parts = (self._parts[0],) if self._parts is not None else ()
        progs = (self.prog, *self.part_progs.values(), self.region_prog, self.region_lean) + parts
        return [p for p in progs if p is not None]

    def _uniform(self, name: str, value=None, data: bytes | None = None) -> None:
        """Set a uniform on every program that uses it (the GLSL compiler drops unused ones)."""
        for prog in self._programs():
            member = prog.get(name, None)  # (a dict look-up; ``name in prog`` walks every member)
            if member is not None:
                if data is not None:
                    member.write(data)
                else:
                    member.value = value

    def _set_static_uniforms(self) -> None:
        lm, ap = self.rig.landmarks, self.appearance
        self._uniform("u_proj", data=self.camera.proj.T.astype("f4").tobytes())
        self._uniform("u_view", data=self.camera.view.T.astype("f4").tobytes())
        self._uniform("u_camera", tuple(float(c) for c in self.camera.eye))
        self._apply_appearance(ap)
        self._uniform("u_eye_l", tuple(float(c) for c in lm["eye_l"]))
        self._uniform("u_eye_r", tuple(float(c) for c in lm["eye_r"]))
        # the procedural brow hair and lip red, on the curves the corrective targets move the skin along
        for name, value in {**brow_shape(lm).uniforms(), **lip_shape(lm).uniforms()}.items():
            self._uniform(name, value)
        self._write_tint_deltas()
        self._apply_light(self.light)

    def _apply_light(self, light: Light) -> None:
        d, c = light.arrays()
        self._uniform("u_light_dir", data=d.tobytes())
        self._uniform("u_light_rgb", data=c.tobytes())
        self._uniform("u_sky", light.sky)
        self._uniform("u_ground", light.ground)

    # (moderngl's ``with ctx`` is not re-entrant: leaving an inner block un-binds the context, so only the
    # public entry points enter it and the helpers they call assume it is current)
    def set_appearance(self, appearance: Appearance) -> None:
        """Change the surface colours (takes effect from the next frame)."""
        with self.ctx:
            self._apply_appearance(appearance)

    def _apply_appearance(self, appearance: Appearance) -> None:
        self.appearance = appearance
        for name in SURFACES:
            self._uniform(f"u_{name}", getattr(appearance, name))
        self._uniform("u_grain", appearance.grain)

    def set_tints(self, tints=()) -> None:
        """Regional tints: up to four ``(vertex_weights (n,) float in 0..1, albedo_delta (3,) linear sRGB)``.

        Each adds ``weight * delta`` to the skin's albedo at every vertex (the weight carries the region's
        soft falloff and the tint's strength). An empty sequence removes all tints.
        """
        tints = tuple((np.asarray(w, np.float32), np.asarray(d, np.float32)) for w, d in tints)
        if len(tints) > MAX_TINTS:
            raise ValueError(f"at most {MAX_TINTS} tints at once, got {len(tints)}")
        weights = np.zeros((len(self._gather), MAX_TINTS), np.float32)
        for i, (w, d) in enumerate(tints):
            if w.shape != (self.rig.n_vertices,) or d.shape != (3,):
                raise ValueError(f"tint {i}: weights must have shape ({self.rig.n_vertices},) and delta (3,)")
            if not (np.isfinite(w).all() and np.isfinite(d).all()):
                raise ValueError(f"tint {i}: weights and delta must be finite")
            weights[:, i] = w[self._gather]
        self.tints = tints
        with self.ctx:
            self.vbo_tint.write(weights.tobytes())
            self._write_tint_deltas()

    def _write_tint_deltas(self) -> None:
        deltas = np.zeros((MAX_TINTS, 3), np.float32)
        for i, (_, d) in enumerate(self.tints):
            deltas[i] = d
        self._uniform("u_tint_delta", data=deltas.tobytes())

    # ------------------------------------------------------------------ drawing
    def model_matrix(self, view: str | None = None, pose: dict | None = None) -> np.ndarray:
        """The 4x4 model matrix for a view plus an optional head pose (yaw/pitch/roll degrees, forward)."""
        pose = dict(pose or {})
        yaw = view_yaw(view or self.view_name) + float(pose.get("yaw_deg", 0.0))
        return self.camera.model(yaw, float(pose.get("pitch_deg", 0.0)), float(pose.get("roll_deg", 0.0)),
                                 float(pose.get("forward", 0.0)))

    def render(self, weights, *, view: str | None = None, light: "str | Light | None" = None,
               pose: dict | None = None, dtype: str = "float", measure: bool = False) -> np.ndarray:
        """Blend ``weights`` ``(K,)`` over the rig's targets, render and read back one image.

        Returns ``(size, size, 4)``: float32 linear RGBA (``dtype='float'``), or sRGB ``uint8``/``uint16``.
        With ``measure=True`` the frame's colour per region (and what the tints changed) is measured too and
        left in :attr:`last_measurement` (a :class:`~stimuli.render.measure.Measurement`).

        Parameters
        ----------
        weights : array_like
            ``(K,)`` shape weights over ``rig.target_names`` (:func:`~stimuli.blend.blend`).
        view : str, optional
            A view of :data:`~stimuli.render.camera.VIEWS` for this frame (default the renderer's).
        light : str or Light, optional
            A light preset of :data:`~stimuli.render.lights.LIGHTS` for this frame only (default the renderer's).
        pose : dict, optional
            Head pose: ``yaw_deg``, ``pitch_deg``, ``roll_deg`` (degrees) and ``forward`` (mesh units,
            decimetres, along +z), each optional (a resolved face's ``head_pose`` has this form).
        dtype : {'float', 'uint8', 'uint16'}
            ``'float'`` for linear light, the others for sRGB-encoded integers.
        measure : bool
            Also measure the colour per region into :attr:`last_measurement`.

        Returns
        -------
        numpy.ndarray
            ``(size, size, 4)`` RGBA, top row first: float32 linear light, or sRGB uint8 / uint16.

        Raises
        ------
        ValueError
            ``weights`` of the wrong shape or not finite, or an unknown ``dtype``.
        stimuli.errors.UnknownNameError
            An unknown ``view`` or ``light``.
        stimuli.errors.RenderError
            The renderer has been closed, or GL reported an error.
        """
        vertices = blend(self.rig, weights)
        return self.render_vertices(vertices, view=view, light=light, pose=pose, dtype=dtype, measure=measure)

    def render_preview(self, weights, *, view: str | None = None, light: "str | Light | None" = None,
                       pose: dict | None = None) -> np.ndarray:
        """A quick look at ``weights``: ``(size, size, 4)`` sRGB ``uint8``, drawn without multisampling and
        encoded to sRGB by GL (within one code value of :meth:`render`'s encoding). The same shading,
        geometry and colours as :meth:`render`, in about half the time on llvmpipe; edges are aliased. For
        interactive use (the designer while its cursor moves), never for stimuli.

        Parameters
        ----------
        weights : array_like
            ``(K,)`` shape weights over ``rig.target_names``.
        view : str, optional
            A view of :data:`~stimuli.render.camera.VIEWS` for this frame (default the renderer's).
        light : str or Light, optional
            A light preset for this frame only (default the renderer's).
        pose : dict, optional
            Head pose, as for :meth:`render`.

        Returns
        -------
        numpy.ndarray
            ``(size, size, 4) uint8`` sRGB RGBA, top row first.

        Raises
        ------
        ValueError
            ``weights`` of the wrong shape or not finite.
        stimuli.errors.UnknownNameError
            An unknown ``view`` or ``light``.
        stimuli.errors.RenderError
            The renderer has been closed, or GL reported an error.
        """
        v = np.asarray(blend(self.rig, weights), np.float32)
        if self.ctx is None:
            raise RenderError("this renderer has been closed")
        with self.ctx:
            return self._draw(v, view, light, pose, "uint8", False, preview=True)

    def render_vertices(self, vertices: np.ndarray, *, view=None, light=None, pose=None, dtype="float",
                        measure: bool = False) -> np.ndarray:
        """Render already-blended vertices ``(n, 3) float32`` (normals are recomputed here)."""
        v = np.asarray(vertices, np.float32)
        if v.shape != self.rig.neutral.shape:
            raise ValueError(f"vertices must have shape {self.rig.neutral.shape}, got {v.shape}")
        if self.ctx is None:
            raise RenderError("this renderer has been closed")
        with self.ctx:
            return self._draw(v, view, light, pose, dtype, measure)

    def _preview_fbo(self):
        """The preview's framebuffers: the face drawn into half floats (lashes blend over what lies behind them at
        full precision), then encoded to sRGB by GL in a copy pass into an 8-bit sRGB texture."""
        if self._preview is None:
            s, ctx = self.size, self.ctx
            linear = self._keep(ctx.texture((s, s), 4, dtype="f2"))
            depth = self._keep(ctx.depth_renderbuffer((s, s)))
            draw = self._keep(ctx.framebuffer(color_attachments=[linear], depth_attachment=depth))
            encoded = self._keep(ctx.texture((s, s), 4, dtype="f1", internal_format=_GL_SRGB8_ALPHA8))
            out = self._keep(ctx.framebuffer(color_attachments=[encoded]))
            prog = self._keep(ctx.program(vertex_shader=_COPY_VERTEX, fragment_shader=_COPY_FRAGMENT))
            copy = self._keep(ctx.vertex_array(prog, []))
            self._preview = (draw, linear, out, copy)
        return self._preview

    def _draw_geometry(self, v, view, pose) -> None:
        """Upload this frame's vertices and normals and set its per-frame uniforms."""
        normals = vertex_normals(v, self.rig.triangles)
        self.vbo_dynamic.write(np.concatenate([v, normals], axis=1)[self._gather].tobytes())
        model = self.model_matrix(view, pose)
        self._uniform("u_mouth_light", self.mouth_opening(v))
        self._uniform("u_model", data=model.T.astype("f4").tobytes())
        self._uniform("u_model_rotation", data=np.ascontiguousarray(model[:3, :3].T, np.float32).tobytes())
        self._set_part_uniforms(v, model)
        ctx = self.ctx
        self.wrinkle_tex.use(location=WRINKLE_TEXTURE_UNIT)
        ctx.enable(moderngl.DEPTH_TEST)
        # back faces are never seen on a valid face (the head is closed, the mouth cavity faces inward);
        # culling them halves the shading work on llvmpipe (the lashes, cards seen from both sides, are drawn
        # without)
        ctx.enable(moderngl.CULL_FACE)
        ctx.front_face = "ccw"

    def _draw(self, v, view, light, pose, dtype, measure, preview: bool = False) -> np.ndarray:
        if measure and self.region_prog is None:
            self._build_region_pass()
        if light is not None:
            self._apply_light(get_light(light))
        self._draw_geometry(v, view, pose)
        ctx = self.ctx
        if preview:
            draw, linear, out, copy = self._preview_fbo()
            draw.use()
            ctx.clear(*self.background, depth=1.0)
            self._draw_face(draw)
            out.use()
            linear.use(0)
            ctx.disable(moderngl.DEPTH_TEST)
            ctx.enable_direct(_GL_FRAMEBUFFER_SRGB)  # the clear colour and every pixel encoded by GL
            copy.render(moderngl.TRIANGLES, vertices=3)
            ctx.disable_direct(_GL_FRAMEBUFFER_SRGB)
            ctx.enable(moderngl.DEPTH_TEST)
            raw = out.read(components=4, dtype="f1")
            if light is not None:
                self._apply_light(self.light)
            check_gl(ctx, "drawing the face (preview)")
            return np.ascontiguousarray(np.frombuffer(raw, np.uint8).reshape(self.size, self.size, 4)[::-1])
        self.fbo.use()
        ctx.clear(*self.background, depth=1.0)
        self._draw_face(self.fbo)
        if self.samples:
            ctx.copy_framebuffer(self.resolve_fbo, self.fbo)
        raw = self.resolve_fbo.read(components=4, dtype="f4")
        img = np.frombuffer(raw, np.float32).reshape(self.size, self.size, 4)[::-1]
        if measure:
            # the region pass after the colour read (bench/README.md: other orders were no faster)
            self._draw_region_pass()
            self.last_measurement = measure_regions(img, *self._read_region_pass())
        if light is not None:
            self._apply_light(self.light)
        check_gl(ctx, "drawing the face")
        return _encode(img, dtype)

    def _set_part_uniforms(self, v: np.ndarray, model: np.ndarray) -> None:
        """This frame's lashes (farthest first through the frame's view) and eye openings."""
        first, count = self.order.lashes
        if count:
            self.ibo.write(self.order.lashes_sorted(v[self._gather], self.camera.view @ model).tobytes(),
                           offset=first * 12)
        openings = self.openings(v)
        self._uniform("u_opening", data=openings.astype(np.float32).tobytes())
        self._uniform("u_inner_corner", data=self.openings.inner_corners(v, openings).astype(np.float32).tobytes())
        self._uniform("u_eye_closed", data=self.openings.closed(openings).astype(np.float32).tobytes())
        centres = np.asarray(self.openings.centres if self.openings.ok else np.zeros((2, 3)), np.float64)
        world = centres @ model[:3, :3].T + model[:3, 3]
        self._uniform("u_eye_world", data=world.astype(np.float32).tobytes())

    def _draw_range(self, vao, part: str, cull: bool = True) -> None:
        """Draw one of :class:`~stimuli.render.parts.DrawOrder`'s ranges (``skin``, ``parts``, ``lashes``)."""
        first, count = getattr(self.order, part)
        if count:
            if not cull:
                self.ctx.disable(moderngl.CULL_FACE)
            vao.render(moderngl.TRIANGLES, vertices=3 * count, first=3 * first)
            if not cull:
                self.ctx.enable(moderngl.CULL_FACE)

    def _draw_face(self, fbo) -> None:
        """The skin, the other opaque parts, then the lashes blended over them (both sides, no depth writes)."""
        self._draw_range(self.vao, "skin")
        self._draw_range(self.part_vaos["eyes"], "eyes")
        self._draw_range(self.part_vaos["mouth"], "mouth")
        if not self.order.lashes[1]:
            return
        ctx = self.ctx
        ctx.enable(moderngl.BLEND)
        # colour over what is there; the alpha channel gains the lash's cover (for transparent backgrounds)
        ctx.blend_func = (moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA, moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA)
        fbo.depth_mask = False
        self._draw_range(self.part_vaos["lashes"], "lashes", cull=False)
        fbo.depth_mask = True
        ctx.disable(moderngl.BLEND)

    # ------------------------------------------------------------------ the part pass
    def render_parts(self, weights, *, view: str | None = None, pose: dict | None = None) -> np.ndarray:
        """Which part of the face each pixel shows: ``(size, size) uint8`` codes of
        :data:`~stimuli.render.parts.PART_NAMES` (0 = background), top row first, one sample per pixel. For
        checks (a gap between lid and eyeball shows the socket; closed lips show no teeth) and masks."""
        v = np.asarray(blend(self.rig, weights), np.float32)
        if self.ctx is None:
            raise RenderError("this renderer has been closed")
        with self.ctx:
            if self._parts is None:
                s = self.size
                prog = self._keep(_program(self.ctx, "parts.frag.glsl"))
                vao = self._keep(self.ctx.vertex_array(prog, self._layout, index_buffer=self.ibo,
                                                       index_element_size=4, skip_errors=True))
                colour = self._keep(self.ctx.renderbuffer((s, s), components=1, dtype="u1"))
                depth = self._keep(self.ctx.depth_renderbuffer((s, s)))
                fbo = self._keep(self.ctx.framebuffer(color_attachments=[colour], depth_attachment=depth))
                self._parts = (prog, vao, fbo)
                self._set_static_uniforms()
            prog, vao, fbo = self._parts
            self._uniform("u_eye_radius", data=np.asarray(self.openings.radii if self.openings.ok else (0.0, 0.0),
                                                          np.float32).tobytes())
            self._draw_geometry(v, view, pose)
            fbo.use()
            fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
            self._draw_range(vao, "skin")
            self._draw_range(vao, "parts")
            self._draw_range(vao, "lashes", cull=False)
            raw = fbo.read(components=1, dtype="u1")
            check_gl(self.ctx, "drawing the part pass")
        return np.ascontiguousarray(np.frombuffer(raw, np.uint8).reshape(self.size, self.size)[::-1])

    # ------------------------------------------------------------------ the region pass
    def _build_region_pass(self) -> None:
        ctx, rig, s = self.ctx, self.rig, self.size
        # two programs: with the tints' added colour (tinted frames) and the lean one (region bits only)
        self.region_prog = self._keep(_program(ctx, "regions.frag.glsl", region_pass=True,
                                               defines=("MEASURE_TINT",)))
        self.region_lean = self._keep(_program(ctx, "regions.frag.glsl", region_pass=True))
        regions = np.zeros((rig.n_vertices, 12), np.float32)
        for i, name in enumerate(MEASURED_REGIONS):
            if name in rig.region_names:
                regions[:, i] = rig.region(name)
        self.vbo_regions = self._keep(ctx.buffer(regions[self._gather].tobytes()))
        layout = self._layout + [(self.vbo_regions, "4f 4f 4f", "in_regions0", "in_regions1", "in_regions2")]
        # (the region pass does not read every attribute; the compiler drops those it ignores)
        self.region_vao = self._keep(ctx.vertex_array(self.region_prog, layout, index_buffer=self.ibo,
                                                      index_element_size=4, skip_errors=True))
        self.region_lean_vao = self._keep(ctx.vertex_array(self.region_lean, layout, index_buffer=self.ibo,
                                                           index_element_size=4, skip_errors=True))
        # the region pass runs at a quarter of the image's resolution from 512 px up (half from 256): a
        # region's mean over whole boxes of 4x4 (2x2) image pixels inside it is the same mean, far cheaper
        self.region_scale = 4 if s >= 512 else 2 if s >= 256 else 1
        rs = s // self.region_scale
        self.region_bits = self._keep(ctx.renderbuffer((rs, rs), components=1, dtype="u2"))
        self.region_added = self._keep(ctx.renderbuffer((rs, rs), components=4, dtype="f4"))
        self.region_depth = self._keep(ctx.depth_renderbuffer((rs, rs)))
        self.region_fbo = self._keep(ctx.framebuffer(color_attachments=[self.region_bits, self.region_added],
                                                     depth_attachment=self.region_depth))
        # untinted frames need only the bits: a lean framebuffer without the colour attachment, which would be
        # cleared and written for nothing
        self.region_fbo_lean = self._keep(ctx.framebuffer(color_attachments=[self.region_bits],
                                                          depth_attachment=self.region_depth))
        self._set_static_uniforms()

    def _draw_region_pass(self) -> None:
        tinted = self.tints != ()
        fbo = self.region_fbo if tinted else self.region_fbo_lean
        fbo.use()
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        vao = self.region_vao if tinted else self.region_lean_vao
        self._draw_range(vao, "skin")
        self._draw_range(vao, "parts")
        self._draw_range(vao, "lashes", cull=False)

    def _read_region_pass(self) -> tuple:
        """The region pass's region bits ``(h, w) uint16``, the tints' added colour ``(h, w, 4) float32`` (rgb,
        then 1; None when no tint is set), both top row first (views of the bottom-up buffers), and the box size
        in image pixels."""
        f = self.region_scale
        rs = self.size // f
        bits = np.frombuffer(self.region_fbo_lean.read(components=1, dtype="u2", attachment=0), np.uint16)
        added = None
        if self.tints != ():
            added = np.frombuffer(self.region_fbo.read(components=4, dtype="f4", attachment=1), np.float32)
            added = added.reshape(rs, rs, 4)[::-1]
        return bits.reshape(rs, rs)[::-1], added, f

    def mouth_opening(self, vertices: np.ndarray) -> float:
        """0..1: how far the lips stand apart on the midline (0 closed as at rest, 1 at 0.15 units or more)."""
        up, low, rest = self._lip_pair
        gap = float(vertices[up, 1] - vertices[low, 1]) - rest
        return float(np.clip(gap / 0.15, 0.0, 1.0))

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Release every GL object (reverse creation order), then the context if this renderer made it."""
        objects, self._objects = self._objects, []
        ctx = self.ctx
        if ctx is None:
            return
        with ctx:
            if objects:
                # bind the default framebuffer first: moderngl re-binds "the current" framebuffer when it
                # creates the next one, and a released one would raise GL_INVALID_OPERATION there
                ctx.detect_framebuffer(0).use()
            for obj in reversed(objects):
                obj.release()
            ctx.gc()
        if self._owns_ctx:
            ctx.release()
        self.ctx = None

    def __enter__(self) -> "FaceRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def parameters(self) -> dict:
        """Everything that fixed this renderer's pictures (recorded with each image)."""
        return {
            "size": self.size,
            "msaa_samples": self.samples,
            "light": self.light.name,
            "background": list(self.background),
            "appearance": self.appearance.as_dict(),
            "wrinkles": self.wrinkle_record(),
            "camera": {"view": self.camera.view.tolist(), "proj": self.camera.proj.tolist(),
                       "fov_y_deg": self.camera.fov_y_deg, "pivot": self.camera.pivot.tolist()},
            "gl_renderer": self.ctx.info.get("GL_RENDERER", "?") if self.ctx else "?",
        }


def _skin_regions(rig) -> np.ndarray:
    """(n, 2) float32 per vertex: the T-zone's weight (forehead, nose and the chin's middle: oilier, shinier
    skin) and the pores' strength (larger on the nose and cheeks, fine on the lips), from the rig's regions
    (a rig without them gets plain skin: 0 and 1)."""
    def region(name):
        return rig.region(name) if name in rig.region_names else np.zeros(rig.n_vertices, np.float32)
    tzone = np.clip(np.maximum(np.maximum(region("forehead"), region("nose")), 0.6 * region("chin")), 0.0, 1.0)
    pores = 1.0 + 0.5 * region("nose") + 0.25 * region("cheeks") - 0.8 * np.maximum(region("lips"),
                                                                                     region("lips_inner"))
    return np.column_stack([tzone, np.clip(pores, 0.1, 2.0)]).astype(np.float32)


def _inner_lip_pair(rig) -> tuple[int, int, float]:
    """The midline vertices of the upper and lower lip nearest the lip seam, and their rest gap."""
    p = rig.neutral
    seam = rig.landmarks.get("lip_seam", rig.landmarks["mouth_center"])
    near = (rig.vertex_material == rig.material_names.index("skin")) & (np.abs(p[:, 0]) < 0.012) & (
        np.abs(p[:, 1] - seam[1]) < 0.04) & (p[:, 2] > seam[2] - 0.12)
    idx = np.flatnonzero(near)
    above, below = idx[p[idx, 1] > seam[1]], idx[p[idx, 1] <= seam[1]]
    if "jawOpen" in rig.target_names and len(idx):
        # upper lip = the vertices the jaw leaves in place, lower lip = those it carries: robust when an
        # identity's thicker lips put inner upper-lip vertices below the seam estimate (stimuli.identity)
        jaw = np.linalg.norm(rig.deltas[rig.target_index("jawOpen")][idx], axis=1)
        moving = jaw > 0.5 * jaw.max()
        if moving.any() and not moving.all():
            above, below = idx[~moving], idx[moving]
    if not len(above) or not len(below):
        return 0, 0, 0.0
    up = int(above[np.argmin(p[above, 1])])
    low = int(below[np.argmax(p[below, 1])])
    return up, low, float(p[up, 1] - p[low, 1])


def _encode(img: np.ndarray, dtype: str) -> np.ndarray:
    if dtype == "float":
        return np.ascontiguousarray(img)
    if dtype not in ("uint8", "uint16"):
        raise ValueError(f"dtype must be 'float', 'uint8' or 'uint16', got {dtype!r}")
    return encode(img, dtype)
