"""The floor under any renderer's frame on this driver: the cheapest frame of the same mesh.

``FloorFrame`` draws facsim's face mesh, blended from the same weights, with facsim's camera, at the same size
and MSAA sample count, but with the least work a frame can do: positions only (no normals, no other attribute),
a fragment shader that writes one constant colour, a multisampled colour buffer (RGBA8 as pyrender's, or float32
RGBA as facsim's linear frame), a resolve blit and the read back. Whatever a renderer shades, it pays at least
this: the blend, the upload, llvmpipe's vertex processing, triangle set-up and multisampled rasterisation of
these triangles, the resolve and the read.

``render_fps.py`` times it beside facsim and pyrender (rows ``floor_flat`` and ``floor_flat_f32``). Its frame
rate over pyrender's is the highest ratio *any* shading of this mesh could reach against pyrender on this
machine: if it is below a target ratio, no change to facsim's shading can meet that target.
"""

from __future__ import annotations

import moderngl
import numpy as np

__all__ = ["FloorFrame"]

_VERTEX = """#version 330 core
uniform mat4 u_mvp;
in vec3 in_pos;
void main() { gl_Position = u_mvp * vec4(in_pos, 1.0); }
"""
_FRAGMENT = """#version 330 core
out vec4 f_colour;
void main() { f_colour = vec4(0.8, 0.6, 0.5, 1.0); }
"""


class FloorFrame:
    """A flat-shaded frame of ``renderer``'s rig on ``renderer``'s own context (see the module docstring)."""

    def __init__(self, renderer, blend_fn, dtype: str = "f1"):
        self.r, self.blend, self.dtype = renderer, blend_fn, dtype
        ctx, s, rig = renderer.ctx, renderer.size, renderer.rig
        samples = renderer.samples or 0
        with ctx:
            self.prog = ctx.program(vertex_shader=_VERTEX, fragment_shader=_FRAGMENT)
            cam = renderer.camera
            mvp = cam.proj @ cam.view @ renderer.model_matrix("frontal")
            self.prog["u_mvp"].write(mvp.T.astype("f4").tobytes())
            self.vbo = ctx.buffer(reserve=rig.n_vertices * 3 * 4, dynamic=True)
            self.ibo = ctx.buffer(rig.triangles.astype(np.uint32).tobytes())
            self.vao = ctx.vertex_array(self.prog, [(self.vbo, "3f", "in_pos")], index_buffer=self.ibo,
                                        index_element_size=4)
            self.msaa = ctx.framebuffer(
                color_attachments=[ctx.renderbuffer((s, s), 4, samples=samples, dtype=dtype)],
                depth_attachment=ctx.depth_renderbuffer((s, s), samples=samples))
            self.resolved = ctx.framebuffer(color_attachments=[ctx.renderbuffer((s, s), 4, dtype=dtype)])
        self.size = s

    def render(self, w) -> np.ndarray:
        """Blend ``w``, draw, resolve and read back ``(size, size, 4)`` uint8 (float32 for ``dtype='f4'``;
        call with the context current)."""
        ctx = self.r.ctx
        self.vbo.write(np.asarray(self.blend(self.r.rig, w), np.float32).tobytes())
        self.msaa.use()
        ctx.enable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        ctx.clear(0.5, 0.5, 0.5, 0.0, depth=1.0)
        self.vao.render(moderngl.TRIANGLES)
        ctx.copy_framebuffer(self.resolved, self.msaa)
        raw = self.resolved.read(components=4, dtype=self.dtype)
        pixels = np.frombuffer(raw, np.uint8 if self.dtype == "f1" else np.float32)
        return pixels.reshape(self.size, self.size, 4)[::-1]

    def close(self) -> None:
        with self.r.ctx:
            for obj in (self.vao, self.resolved, self.msaa, self.ibo, self.vbo, self.prog):
                obj.release()
