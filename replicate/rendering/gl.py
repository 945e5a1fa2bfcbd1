"""Perspective images of a pybullet scene drawn with OpenGL, offscreen, through EGL.

ModernGL on EGL: Mesa's llvmpipe on a CPU, a GPU's EGL driver where there is one, the same
code. The scene stays pybullet's: every frame the renderer draws the visual shapes of every
body of the client (``replicate.rendering.scene``: boxes, spheres, cylinders, capsules and
OBJ and STL meshes, with their rgba colours) at the poses pybullet reports.

Pixel convention: OpenCV's (the centre of the top-left pixel is (0, 0)). The projection
matrix is ``projection_matrix`` of ``replicate.rendering.perspective`` with no offset
(OpenGL samples pixel centres at half-integer window coordinates, which that matrix
assumes), its y row negated, ``diag(1, -1, 1, 1) P``: image row j is then window row j
counted from the bottom, so the pixels read back come in the image's order with no flip.

Lighting, as TinyRenderer's (``PerspectiveRenderer``): a fixed light towards
``LIGHT_DIRECTION`` (world frame f), each colour channel ``floor(255 c (a + d max(n . l, 0)))``
with ``a = LIGHT_AMBIENT``, ``d = LIGHT_DIFFUSE``, ``c`` the shape's colour and ``n`` its
normal turned towards the viewer (two-sided), then grey ``0.299 R + 0.587 G + 0.114 B``.
Empty space is white. Only the part of the image that sees a shape is drawn
(``seen_windows`` of ``replicate.rendering.perspective``); a window of the image is drawn as
the image of the camera cropped to it (``cropped``).

Anti-aliasing: ``samples``-fold multisampling (MSAA; llvmpipe offers up to 4) at a k times
finer pixel grid (``supersampled``), then one resolve pass that averages, for each output
pixel, the ``samples`` samples of its k x k fine pixels: the mean over its ``k^2 samples``
coverage samples, rounded once to uint8.

One OpenGL context per process (``context()``), made current before each render: other
contexts in the process do not disturb it. A process forked from one that started OpenGL
has none (``unavailable`` says so; ``auto`` falls back to TinyRenderer there): llvmpipe
would hang. Framebuffers and vertex buffers are cached in the context and shared by every
renderer of the process.
"""

from __future__ import annotations

import os
from ctypes.util import find_library
from functools import cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from replicate.bullet import silenced
from replicate.cameras import CameraModel
from replicate.geometry import Array, inverse, transform_points
from replicate.rendering.perspective import (
    LIGHT_AMBIENT,
    LIGHT_DIFFUSE,
    LIGHT_DIRECTION,
    Window,
    cropped,
    in_frustum,
    projection_matrix,
    seen_part,
    supersampled,
    view_matrix,
)
from replicate.rendering.scene import Geometry, scene_of, triangles

EGL_PACKAGES = ("libegl1", "libgl1", "libgl1-mesa-dri")
"""The Debian packages that give an EGL context on a CPU (Mesa's llvmpipe): libEGL and
libGL (glvnd; libegl1 brings Mesa's EGL vendor, libegl-mesa0) and the llvmpipe driver."""

ENABLE = f"OpenGL needs EGL (Debian: apt install {' '.join(EGL_PACKAGES)})"
"""How to enable the OpenGL renderer, for messages."""

MAX_SAMPLES = 4
"""The most MSAA samples asked for: llvmpipe's limit."""

Y_FLIP = np.diag([1.0, -1.0, 1.0, 1.0])
"""Negates y_ndc: image row j is window row j counted from the bottom (module docstring)."""

_DRAW_VERTEX = """
#version 330
uniform mat4 clip_from_v;
uniform mat3 fRv;
in vec3 position;
in vec3 normal;
out vec3 normal_w;
void main() {
    gl_Position = clip_from_v * vec4(position, 1.0);
    normal_w = fRv * normal;
}
"""

_DRAW_FRAGMENT = """
#version 330
uniform vec3 colour;
uniform vec3 light;
uniform float ambient;
uniform float diffuse;
in vec3 normal_w;
out float grey;
void main() {
    vec3 n = normalize(normal_w) * (gl_FrontFacing ? 1.0 : -1.0);
    vec3 rgb = floor(255.0 * colour * (ambient + diffuse * max(dot(n, light), 0.0)));
    grey = dot(min(rgb, 255.0), vec3(0.299, 0.587, 0.114)) / 255.0;
}
"""

_RESOLVE_VERTEX = """
#version 330
void main() {  // one triangle over the viewport
    vec2 corner = vec2(float((gl_VertexID & 1) << 2), float((gl_VertexID & 2) << 1));
    gl_Position = vec4(corner - 1.0, 0.0, 1.0);
}
"""

_RESOLVE_FRAGMENT = """
#version 330
uniform SAMPLER fine;
const int k = K_FINE;
const int samples = N_SAMPLES;
out float grey;
void main() {
    ivec2 base = ivec2(gl_FragCoord.xy) * k;
    float sum = 0.0;
    for (int dy = 0; dy < k; ++dy)
        for (int dx = 0; dx < k; ++dx)
            for (int s = 0; s < samples; ++s)
                sum += texelFetch(fine, base + ivec2(dx, dy), s).r;
    grey = sum / float(k * k * samples);
}
"""


_STARTED_IN: set[int] = set()
"""The processes that created a context (a fork inherits its parent's)."""


@cache
def _context_of(pid: int) -> Any:
    """The OpenGL context of process ``pid``. A process forked from one that created a
    context gets none: llvmpipe's threads do not survive the fork and a new context's first
    draw would hang. Mesa's own warnings on a failed start (written to fd 2) are silenced:
    the caller says why."""
    import moderngl

    if _STARTED_IN - {pid}:
        raise RuntimeError("forked from a process that started OpenGL")
    with silenced():
        ctx = moderngl.create_context(standalone=True, backend="egl", require=330)
    _STARTED_IN.add(pid)
    return ctx


def context() -> Any:
    """The process's ModernGL context (EGL, OpenGL 3.3 core or later), created on first use."""
    return _context_of(os.getpid())


def unavailable() -> str | None:
    """Why no EGL context can be created here, in a few words; None when one can."""
    if os.environ.get("REPLICATE_NO_GL"):
        return "REPLICATE_NO_GL is set"
    return _reason(os.getpid())


@cache
def _reason(pid: int) -> str | None:
    """Why process ``pid`` has no EGL context (tried once), or None."""
    try:
        import moderngl  # noqa: F401
    except ImportError as exc:
        return f"moderngl is not installed ({exc})"
    missing = [lib for lib in ("EGL", "GL") if find_library(lib) is None]
    if missing:
        return "no " + " or ".join(f"lib{lib}.so.1" for lib in missing) + " found"
    try:
        context()
    except Exception as exc:  # glcontext reports EGL's failures as plain Exceptions
        return f"no EGL context ({str(exc).strip().splitlines()[0]})"
    return None


@cache
def _draw_program(ctx: Any) -> Any:
    """The program that draws shapes, lit (module docstring)."""
    draw = ctx.program(vertex_shader=_DRAW_VERTEX, fragment_shader=_DRAW_FRAGMENT)
    light = np.asarray(LIGHT_DIRECTION, dtype=float)
    draw["light"].value = tuple(light / np.linalg.norm(light))
    draw["ambient"].value = LIGHT_AMBIENT
    draw["diffuse"].value = LIGHT_DIFFUSE
    return draw


@cache
def _resolve_pass(ctx: Any, k: int, samples: int) -> tuple[Any, Any]:
    """The resolve program of k x k fine pixels of ``samples`` samples, and its vertex array."""
    sampler = "sampler2DMS" if samples > 1 else "sampler2D"
    fragment = _RESOLVE_FRAGMENT.replace("SAMPLER", sampler).replace("K_FINE", str(k))
    fragment = fragment.replace("N_SAMPLES", str(samples))
    program = ctx.program(vertex_shader=_RESOLVE_VERTEX, fragment_shader=fragment)
    return program, ctx.vertex_array(program, [])


@cache
def _vertex_array(ctx: Any, geometry: Geometry) -> Any:
    """The vertex array of a geometry's triangles, for the draw program."""
    positions, normals = triangles(geometry)
    data = np.hstack([positions, normals]).astype("f4")
    buffer = ctx.buffer(data.tobytes())
    return ctx.vertex_array(_draw_program(ctx), [(buffer, "3f 3f", "position", "normal")])


@cache
def _framebuffers(
    ctx: Any, fine_size: tuple[int, int], samples: int, size: tuple[int, int]
) -> tuple[Any, Any, Any]:
    """The framebuffer of the fine grid (multisampled unless ``samples`` is 1), its colour
    texture, and the framebuffer of the resolved image."""
    ms = 0 if samples == 1 else samples  # a 1-sample multisampled texture is offset in llvmpipe
    colour = ctx.texture(fine_size, 1, samples=ms, dtype="f1")
    depth = ctx.depth_renderbuffer(fine_size, samples=ms)
    fine = ctx.framebuffer(color_attachments=[colour], depth_attachment=depth)
    resolved = ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, 1, dtype="f1")])
    return fine, colour, resolved


class GLRenderer:
    """Grayscale images of a pybullet scene through a pinhole camera, drawn by OpenGL (module
    docstring): k times supersampled per axis, with ``samples``-fold MSAA (1: none)."""

    def __init__(
        self,
        camera: CameraModel,
        supersampling: int = 2,
        samples: int = MAX_SAMPLES,
        near: float = 0.05,
        far: float = 5.0,
    ) -> None:
        if not camera.perspective:
            raise ValueError("GLRenderer: the camera must be a pinhole (perspective)")
        if supersampling < 1:
            raise ValueError("GLRenderer: supersampling must be a positive integer")
        if not 1 <= samples <= MAX_SAMPLES:
            raise ValueError(f"GLRenderer: samples must be 1 to {MAX_SAMPLES}")
        if not 0 < near < far:
            raise ValueError("GLRenderer: need 0 < near < far")
        reason = _reason(os.getpid())
        if reason is not None:
            raise RuntimeError(f"GLRenderer: {reason}; {ENABLE}")
        self.camera, self.supersampling, self.samples = camera, supersampling, samples
        self.near, self.far = near, far

    @property
    def ctx(self) -> Any:
        """The process's context (``context()``: none in a fork of a process that has one)."""
        return context()

    def render(
        self, client: int, fMc: ArrayLike, window: Window | None = None, dots_only: bool = False
    ) -> NDArray[np.uint8]:
        """The image (height x width, uint8) seen from the camera pose ``fMc`` (world frame f);
        with ``window`` (x, y, width, height), only that part of it; with ``dots_only``, only
        around the dots (``seen_part``)."""
        if window is None:
            return seen_part(self, client, fMc, dots_only)
        _, _, w, h = window
        k, camera = self.supersampling, self.camera
        fine = supersampled(cropped(camera, window), k)
        P = Y_FLIP @ np.reshape(projection_matrix(fine, self.near, self.far), (4, 4)).T
        V = np.reshape(view_matrix(fMc), (4, 4)).T
        size = (camera.width, camera.height)
        with self.ctx:
            fbo, colour, resolved = _framebuffers(
                self.ctx, (k * size[0], k * size[1]), self.samples, size
            )
            self._draw(client, fbo, P @ V, fine, np.asarray(fMc, dtype=float))
            return self._resolve(colour, resolved, (w, h))

    def _draw(
        self, client: int, fbo: Any, clip_from_w: Array, fine: CameraModel, fMc: Array
    ) -> None:
        """Clears and draws the scene into the fine framebuffer's bottom-left part, the image
        of the fine camera ``fine``; the shapes whose boxes lie outside its frustum are not
        drawn (``in_frustum``: they have no pixel there)."""
        ctx = self.ctx
        draw = _draw_program(ctx)
        fbo.use()
        fbo.viewport = (0, 0, fine.width, fine.height)
        fbo.scissor = (0, 0, fine.width, fine.height)
        ctx.enable(ctx.DEPTH_TEST)
        ctx.front_face = "cw"  # counter-clockwise triangles turn clockwise under the y flip
        fbo.clear(1.0, 1.0, 1.0, 1.0, depth=1.0)
        scene = scene_of(client)
        poses = scene.poses(client)
        corners_c = transform_points(inverse(fMc), scene.corners_w(client, poses))
        seen = in_frustum(fine, corners_c, self.near, self.far)
        for shape, fMv, drawn in zip(scene.shapes, poses, seen, strict=True):
            if not drawn:
                continue
            draw["clip_from_v"].write((clip_from_w @ fMv).T.astype("f4").tobytes())
            draw["fRv"].write(fMv[:3, :3].T.astype("f4").tobytes())
            draw["colour"].value = shape.rgba[:3]
            _vertex_array(ctx, shape.geometry).render()

    def _resolve(self, colour: Any, resolved: Any, size: tuple[int, int]) -> NDArray[np.uint8]:
        """Averages the fine samples of each output pixel of ``size`` (module docstring)."""
        ctx = self.ctx
        resolve, quad = _resolve_pass(ctx, self.supersampling, self.samples)
        resolved.use()
        resolved.viewport = (0, 0, *size)
        ctx.disable(ctx.DEPTH_TEST)
        colour.use(0)
        resolve["fine"].value = 0
        quad.render(vertices=3)
        data = resolved.read(viewport=(0, 0, *size), components=1, alignment=1)
        return np.frombuffer(data, dtype=np.uint8).reshape(size[1], size[0])


def gl_faces(camera: CameraModel, near: float, far: float) -> GLRenderer:
    """The fish-eye's faces drawn by OpenGL: not supersampled (the fish-eye image is), with
    ``MAX_SAMPLES``-fold MSAA."""
    return GLRenderer(camera, 1, MAX_SAMPLES, near, far)
