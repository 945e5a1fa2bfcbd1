"""The visual shapes of a pybullet scene, as pybullet reports them: what the OpenGL renderer
draws, and what every renderer bounds to draw only the part of an image that sees a shape.

Each shape is one entry of ``p.getVisualShapeData`` of a body: its geometry (box of full
extents ``dimensions``, sphere of radius ``dimensions[0]``, cylinder or capsule of length
``dimensions[0]`` along its z and radius ``dimensions[1]``, or a mesh, OBJ or binary STL,
scaled by ``dimensions``), its rgba colour and its visual frame v in its link's frame l, ``lMv``.
Each frame the link frames come from pybullet: ``fMl`` of a link is its URDF frame
(``getLinkState``, entries 4 and 5); that of a base is its inertial frame
(``getBasePositionAndOrientation``) times the inverse of the inertial frame in the link
frame (``getDynamicsInfo``, entries 3 and 4). A shape's pose is ``fMv = fMl lMv``.

Triangles are given in the visual frame with their scale applied, as unindexed vertices and
normals (flat on boxes and meshes, smooth on spheres, cylinders' sides and capsules).
Planes have no visual in pybullet (its renderers draw none) and are skipped; textures are
not read (a shape has its rgba colour alone).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np

from replicate.bullet import p
from replicate.geometry import Array

SEGMENTS = 64
"""Segments around a cylinder, capsule or sphere."""

Geometry = tuple[int, tuple[float, ...], str]
"""(p.GEOM_* type, dimensions, mesh file): what a shape's triangles depend on."""


@dataclass(frozen=True, eq=False)
class VisualShape:
    """One visual of a body: the link it hangs on (-1: the base), its geometry, its frame v in
    the link frame (``lMv``) and its colour (r, g, b, a in [0, 1])."""

    body: int
    link: int
    geometry: Geometry
    lMv: Array
    rgba: tuple[float, float, float, float]
    corners_v: Array = field(init=False)

    def __post_init__(self) -> None:
        positions, _ = triangles(self.geometry)
        lo, hi = positions.min(axis=0), positions.max(axis=0)
        corners = np.array(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        )
        object.__setattr__(self, "corners_v", corners)


DARK_GREY = 0.5
"""A shape whose colour's grey (0.299 r + 0.587 g + 0.114 b) is below this renders darker
than 128 however it is lit (ambient plus diffuse at most 1): a blob for the dot detector
(``replicate.vision.detect_dots``, threshold 128); the lighter ones (the plate, the arm's
links) never are."""


def _grey(rgba: tuple[float, ...]) -> float:
    return 0.299 * rgba[0] + 0.587 * rgba[1] + 0.114 * rgba[2]


def _matrix(position: tuple[float, ...], quaternion: tuple[float, ...]) -> Array:
    """aMb from b's origin in a and the quaternion (x, y, z, w) of aRb."""
    M = np.eye(4)
    M[:3, :3] = np.reshape(p.getMatrixFromQuaternion(quaternion), (3, 3))
    M[:3, 3] = position
    return M


class Scene:
    """The drawable shapes of a pybullet client, read again whenever its visual shape data
    change (bodies loaded or removed, colours changed), and their poses each frame."""

    def __init__(self) -> None:
        self._data: tuple = ()
        self.shapes: list[VisualShape] = []
        self.corners = np.zeros((0, 8, 3))
        """The corners (n, 8, 3) of the shapes' bounding boxes, each in its visual frame."""
        self.dark = np.zeros(0, dtype=bool)
        """The shapes the dot detector sees: whose grey, lit at its brightest, is dark."""

    def update(self, client: int) -> bool:
        """Reads the client's visual shapes; whether they changed since the last call."""
        bodies = [
            p.getBodyUniqueId(i, physicsClientId=client)
            for i in range(p.getNumBodies(physicsClientId=client))
        ]
        data = tuple((b, tuple(p.getVisualShapeData(b, physicsClientId=client))) for b in bodies)
        if data == self._data:
            return False
        self._data = data
        self.shapes = [
            VisualShape(
                body, s[1], (s[2], tuple(s[3]), s[4].decode()), _matrix(s[5], s[6]), tuple(s[7])
            )
            for body, shapes in data
            for s in shapes
            if s[2] != p.GEOM_PLANE
        ]
        self.corners = np.array([s.corners_v for s in self.shapes]).reshape(-1, 8, 3)
        self.dark = np.array([_grey(s.rgba) < DARK_GREY for s in self.shapes], dtype=bool)
        return True

    def poses(self, client: int) -> Array:
        """The poses fMv (n, 4, 4) of the shapes now (module docstring)."""
        links = {}
        for body in {s.body for s in self.shapes}:
            links[body, -1] = _base_frame(client, body)
            n = p.getNumJoints(body, physicsClientId=client)
            if n:
                states = p.getLinkStates(
                    body, list(range(n)), computeForwardKinematics=True, physicsClientId=client
                )
                for link, state in enumerate(states):
                    links[body, link] = _matrix(state[4], state[5])
        return np.array([links[s.body, s.link] @ s.lMv for s in self.shapes]).reshape(-1, 4, 4)

    def corners_w(self, client: int, fMv: Array | None = None) -> Array:
        """The corners (n, 8, 3) of the shapes' bounding boxes now (at the poses ``fMv`` of
        ``poses`` where given), in the world frame f."""
        fMv = self.poses(client) if fMv is None else fMv
        return np.einsum("nij,nkj->nki", fMv[:, :3, :3], self.corners) + fMv[:, None, :3, 3]


def _base_frame(client: int, body: int) -> Array:
    """fMl of a body's base link: its inertial frame's pose times the inverse of lMi."""
    fMi = _matrix(*p.getBasePositionAndOrientation(body, physicsClientId=client))
    info = p.getDynamicsInfo(body, -1, physicsClientId=client)
    lMi = _matrix(info[3], info[4])
    return fMi @ np.linalg.inv(lMi)


@cache
def triangles(geometry: Geometry) -> tuple[Array, Array]:
    """Vertices and normals (3n, 3), float32, of the triangles of a geometry (module
    docstring), in the visual frame."""
    kind, dims, mesh_file = geometry
    if kind == p.GEOM_BOX:
        positions = _box(np.asarray(dims[:3]) / 2)
        normals = _flat_normals(positions)
    elif kind == p.GEOM_SPHERE:
        positions, normals = _capsule(dims[0], 0.0)
    elif kind == p.GEOM_CYLINDER:
        positions, normals = _cylinder(dims[1], dims[0])
    elif kind == p.GEOM_CAPSULE:
        positions, normals = _capsule(dims[1], dims[0])
    elif kind == p.GEOM_MESH:
        positions = mesh_triangles(mesh_file) * np.asarray(dims[:3])
        normals = _flat_normals(positions)
    else:
        raise ValueError(
            f"visual geometry type {kind} is not drawn (box, sphere, cylinder, capsule, mesh)"
        )
    return positions.astype(np.float32), normals.astype(np.float32)


def _flat_normals(positions: Array) -> Array:
    """The unit normal of each triangle (counter-clockwise vertices), repeated on its vertices."""
    a, b, c = positions[0::3], positions[1::3], positions[2::3]
    n = np.cross(b - a, c - a)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    return np.repeat(n, 3, axis=0)


def _box(half: Array) -> Array:
    """The 12 triangles of a box of half extents ``half`` centred on the origin."""
    triangles_ = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            u, v = (axis + 1) % 3, (axis + 2) % 3
            quad = np.zeros((4, 3))
            quad[:, axis] = sign
            quad[:, u] = [-1, 1, 1, -1]
            quad[:, v] = [-1, -1, 1, 1]
            if sign < 0:
                quad = quad[::-1]
            triangles_ += [quad[[0, 1, 2]], quad[[0, 2, 3]]]
    return np.concatenate(triangles_) * half


def _grid(points: Array, normals: Array) -> tuple[Array, Array]:
    """Triangles of a (rows, columns) grid of points and normals, closed around the columns."""
    rows, cols = points.shape[:2]
    i, j = np.meshgrid(np.arange(rows - 1), np.arange(cols), indexing="ij")
    j1 = (j + 1) % cols
    quads = [(i, j), (i + 1, j), (i + 1, j1), (i, j), (i + 1, j1), (i, j1)]
    index = np.stack([r * cols + c for r, c in quads], axis=-1).reshape(-1)
    return points.reshape(-1, 3)[index], normals.reshape(-1, 3)[index]


def _capsule(radius: float, length: float) -> tuple[Array, Array]:
    """A capsule along z (two hemispheres of ``radius`` joined by a cylinder of ``length``);
    a sphere when ``length`` is 0."""
    theta = np.linspace(0.0, np.pi, SEGMENTS // 2 + 1)  # from the +z pole
    phi = np.linspace(0.0, 2 * np.pi, SEGMENTS, endpoint=False)
    t, f = np.meshgrid(theta, phi, indexing="ij")
    n = np.stack([np.sin(t) * np.cos(f), np.sin(t) * np.sin(f), np.cos(t)], axis=-1)
    n = np.concatenate([n[: SEGMENTS // 4 + 1], n[SEGMENTS // 4 :]])  # equator twice
    shift = np.zeros_like(n)
    shift[: SEGMENTS // 4 + 1, :, 2] = length / 2
    shift[SEGMENTS // 4 + 1 :, :, 2] = -length / 2
    return _grid(radius * n + shift, n)


def _cylinder(radius: float, length: float) -> tuple[Array, Array]:
    """A cylinder along z centred on the origin: smooth side, flat caps."""
    phi = np.linspace(0.0, 2 * np.pi, SEGMENTS, endpoint=False)
    ring = np.stack([np.cos(phi), np.sin(phi), 0 * phi], axis=-1)
    side_n = np.stack([ring, ring])
    side_p = radius * side_n + np.array([[[0, 0, length / 2]], [[0, 0, -length / 2]]])
    side = _grid(side_p, side_n)
    caps = []
    for z in (length / 2, -length / 2):
        centre = np.array([0.0, 0.0, z])
        rim = radius * ring + centre
        tri = np.stack([np.broadcast_to(centre, rim.shape), rim, np.roll(rim, -1, axis=0)], 1)
        caps.append(tri if z > 0 else tri[:, ::-1])
    caps_p = np.concatenate(caps).reshape(-1, 3)
    return np.concatenate([side[0], caps_p]), np.concatenate([side[1], _flat_normals(caps_p)])


STL_HEADER = 84  # bytes: an 80-byte header, then the triangle count (uint32)
STL_TRIANGLE = np.dtype([("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("attribute", "<u2")])


@cache
def mesh_triangles(path: str) -> Array:
    """The triangles (3n, 3) of a mesh file: a Wavefront OBJ or a binary STL (as the
    xArm's URDF has); ValueError for another kind."""
    suffix = Path(path).suffix.lower()
    if suffix == ".obj":
        return obj_triangles(path)
    if suffix == ".stl":
        return stl_triangles(path)
    raise ValueError(f"mesh {path}: only OBJ and binary STL meshes are drawn")


def stl_triangles(path: str) -> Array:
    """The triangles (3n, 3) of a binary STL file (its normals recomputed from the
    vertices' order, as for an OBJ's faces)."""
    data = Path(path).read_bytes()
    count = int(np.frombuffer(data, "<u4", 1, STL_HEADER - 4)[0]) if len(data) >= STL_HEADER else -1
    if count < 0 or len(data) != STL_HEADER + count * STL_TRIANGLE.itemsize:
        raise ValueError(f"mesh {path}: not a binary STL file (an ASCII one is not drawn)")
    triangles_ = np.frombuffer(data, STL_TRIANGLE, count, STL_HEADER)["vertices"]
    return triangles_.reshape(-1, 3).astype(float)


def obj_triangles(path: str) -> Array:
    """The triangles (3n, 3) of a Wavefront OBJ file's faces (polygons split as fans)."""
    vertices: list[list[float]] = []
    faces: list[list[int]] = []
    for line in Path(path).read_text().splitlines():
        fields = line.split()
        if not fields:
            continue
        if fields[0] == "v":
            vertices.append([float(x) for x in fields[1:4]])
        elif fields[0] == "f":
            index = [int(f.split("/")[0]) for f in fields[1:]]
            index = [i - 1 if i > 0 else len(vertices) + i for i in index]
            faces += [[index[0], index[k], index[k + 1]] for k in range(1, len(index) - 1)]
    return np.asarray(vertices)[np.asarray(faces).reshape(-1)]


_SCENES: dict[int, Scene] = {}


def scene_of(client: int) -> Scene:
    """The scene of a client, its shapes read again if they changed (one per client id)."""
    scene = _SCENES.setdefault(client, Scene())
    scene.update(client)
    return scene
