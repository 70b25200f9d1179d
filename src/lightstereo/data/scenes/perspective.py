"""Perspective scenes: planar polygons in camera coordinates, projected into layers.

The driving and room families are built from planar convex polygons in camera coordinates (metres;
x right, y down, z forward), projected by a pinhole camera. A plane n.P = h seen by a rectified pair of
baseline B has disparity d(x, y) = B / h * (n_x (x - cx) + n_y (y - cy) + n_z f): affine in (x, y), so each
polygon is one Layer with a slanted-plane disparity and the renderer's exact right view and occlusion
mask carry over unchanged. Textures are painted in plane coordinates (perspective-correct), then stored
in left-image coordinates like every other layer.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .rendering import Layer, Shape
from .textures import _weak_texture, make_texture

MAX_SLOPE_X = 0.8  # dd/dx above this would fold the right view (and near 1 the surface is edge-on to it)


@dataclass
class Camera:
    """A rectified pinhole pair: focal length and principal point in pixels, baseline in metres."""

    f: float
    cx: float
    cy: float
    baseline: float = 1.0

    def project(self, points: np.ndarray) -> np.ndarray:
        """``[N, 3]`` camera-frame points (z > 0) to ``[N, 2]`` left-image pixels."""
        return np.stack([self.cx + self.f * points[:, 0] / points[:, 2],
                         self.cy + self.f * points[:, 1] / points[:, 2]], axis=1)


@dataclass
class Face:
    """A planar convex polygon in camera coordinates and how to paint it.

    ``corners`` is ``[N, 3]`` in order around the polygon; the texture's axes run along
    ``corners[1] - corners[0]`` and ``corners[-1] - corners[0]``, ``texel`` metres per texture pixel.
    """

    corners: np.ndarray
    texture: np.ndarray  # float32 [h, w, 3], plane coordinates
    texel: float
    light: tuple | None = None  # (position [3], strength, ambient): smooth point-light shading
    origin: np.ndarray | None = None  # texture origin on the plane; None: corners[0]

    def plane(self) -> tuple[np.ndarray, float]:
        """Unit normal ``n`` and offset ``h > 0`` with ``n . P = h`` on the face."""
        c = self.corners
        n = np.cross(c[1] - c[0], c[-1] - c[0])
        n = n / max(float(np.linalg.norm(n)), 1e-12)
        h = float(n @ c[0])
        return (n, h) if h >= 0 else (-n, -h)


def _clip_polygon(points: np.ndarray, axis_value, keep_above: bool, axis: int) -> np.ndarray:
    """Sutherland-Hodgman: the part of a convex polygon with ``p[axis] >= v`` (or ``<=``)."""
    out = []
    n = len(points)
    for i in range(n):
        p, q = points[i], points[(i + 1) % n]
        sp = (p[axis] - axis_value) if keep_above else (axis_value - p[axis])
        sq = (q[axis] - axis_value) if keep_above else (axis_value - q[axis])
        if sp >= 0:
            out.append(p)
        if (sp >= 0) != (sq >= 0):
            out.append(p + (q - p) * (sp / (sp - sq)))
    return np.array(out, dtype=np.float64).reshape(-1, points.shape[1])


def _convex_polygon_shape(points: np.ndarray) -> Shape:
    """A ``polygon`` Shape (half-planes around the centroid) for convex ``[N, 2]`` image points."""
    c = points.mean(axis=0)
    halfplanes = []
    for i in range(len(points)):
        p, q = points[i], points[(i + 1) % len(points)]
        e = q - p
        length = float(np.hypot(*e))
        if length < 1e-9:
            continue
        nx, ny = e[1] / length, -e[0] / length
        off = nx * (p[0] - c[0]) + ny * (p[1] - c[1])
        if off < 0:  # make the normal point away from the centroid
            nx, ny, off = -nx, -ny, -off
        halfplanes.append((float(nx), float(ny), float(off)))
    r = float(np.hypot(*(points - c).T).max())
    return Shape("polygon", float(c[0]), float(c[1]), 0.0, {"r": r, "halfplanes": halfplanes})


def _projected_in_box(face: Face, cam: Camera, z_near: float, x_range: tuple[float, float],
                      y_range: tuple[float, float]) -> np.ndarray | None:
    """The face clipped to ``z >= z_near``, projected, then clipped to a box (None when nothing is left)."""
    pts = _clip_polygon(face.corners, z_near, True, 2)
    if len(pts) < 3:
        return None
    pts = cam.project(pts)
    for axis, (lo, hi) in ((0, x_range), (1, y_range)):
        pts = _clip_polygon(pts, lo, True, axis)
        if len(pts) < 3:
            return None
        pts = _clip_polygon(pts, hi, False, axis)
        if len(pts) < 3:
            return None
    return pts


def _face_image_polygon(face: Face, cam: Camera, height: int, width_ext: int,
                        z_near: float) -> np.ndarray | None:
    return _projected_in_box(face, cam, z_near, (-2.0, width_ext + 2.0), (-1.0, height + 1.0))


def _face_disparity_coefficients(face: Face, cam: Camera) -> tuple[float, float, float] | None:
    """``(d at (cx, cy), dd/dx, dd/dy)`` of the face's plane, or None when it is edge-on."""
    n, h = face.plane()
    if h < 1e-6:
        return None
    b = cam.baseline
    return b * cam.f * n[2] / h, b * n[0] / h, b * n[1] / h


def _paint_face(face: Face, cam: Camera, x0: int, y0: int, x1: int, y1: int) -> np.ndarray:
    """The face's texture resampled on the left-image pixel grid of its box (perspective-correct)."""
    n, h = face.plane()
    xs = (np.arange(x0, x1, dtype=np.float64) - cam.cx) / cam.f
    ys = (np.arange(y0, y1, dtype=np.float64) - cam.cy) / cam.f
    rx, ry = np.meshgrid(xs, ys)
    denom = n[0] * rx + n[1] * ry + n[2]
    depth = h / np.maximum(denom, 1e-3)  # z of the ray's hit; pixels beyond the plane's horizon are never shown
    depth = np.minimum(depth, 1e4)
    pts = np.stack([rx * depth, ry * depth, depth], axis=-1)
    origin = face.corners[0] if face.origin is None else face.origin
    ax_s = face.corners[1] - origin
    ax_t = face.corners[-1] - origin
    ax_s = ax_s / np.linalg.norm(ax_s)
    ax_t = ax_t - ax_s * (ax_t @ ax_s)
    ax_t = ax_t / np.linalg.norm(ax_t)
    rel = pts - origin
    th, tw = face.texture.shape[:2]
    s = np.clip(rel @ ax_s / face.texel, -tw, 2 * tw).astype(np.float32)
    t = np.clip(rel @ ax_t / face.texel, -th, 2 * th).astype(np.float32)
    sharp = cv2.remap(face.texture, s, t, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
    # Far away one pixel spans many texels: blend towards a blurred copy there (a crude mip-map).
    footprint = (depth / cam.f / face.texel).astype(np.float32)
    blurred_tex = cv2.GaussianBlur(face.texture, (0, 0), 2.5)
    blurred = cv2.remap(blurred_tex, s, t, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
    w = np.clip((footprint - 1.0) / 3.0, 0.0, 1.0)[..., None]
    tex = sharp * (1 - w) + blurred * w
    if face.light is not None:
        pos, strength, ambient = face.light
        to_light = np.asarray(pos, np.float64) - pts
        dist = np.linalg.norm(to_light, axis=-1)
        # Lambert with inverse-square fall-off, the normal turned towards the camera.
        lambert = np.clip(-(to_light @ n) / np.maximum(dist, 1e-3), 0, 1) / np.maximum(dist * dist, 0.25)
        tex = tex * np.minimum(ambient + strength * lambert, 1.6)[..., None].astype(np.float32)
    tex = cv2.GaussianBlur(np.ascontiguousarray(tex, dtype=np.float32), (0, 0), 0.6)
    return np.clip(tex, 0, 255).astype(np.float32)


def faces_to_layers(faces: list[Face], cam: Camera, height: int, width: int, max_disp: float,
                    z_near: float = 0.2) -> list[Layer]:
    """One Layer per face that is in front of the camera, inside the view and not edge-on.

    Faces whose plane has ``dd/dx >= MAX_SLOPE_X`` (nearly edge-on to the right camera) are dropped.
    """
    width_ext = width + int(max_disp) + 2
    layers = []
    for face in faces:
        coeffs = _face_disparity_coefficients(face, cam)
        if coeffs is None or coeffs[1] >= MAX_SLOPE_X:
            continue
        pts = _face_image_polygon(face, cam, height, width_ext, z_near)
        if pts is None:
            continue
        x0 = int(max(-2, math.floor(pts[:, 0].min()) - 1))
        x1 = int(min(width_ext + 2, math.ceil(pts[:, 0].max()) + 2))
        y0 = int(max(0, math.floor(pts[:, 1].min()) - 1))
        y1 = int(min(height, math.ceil(pts[:, 1].max()) + 2))
        if x1 - x0 < 2 or y1 - y0 < 1:
            continue
        d0, gx, gy = coeffs
        layers.append(Layer(_convex_polygon_shape(pts), float(d0), float(gx), float(gy), 0.0, 0.0, cam.cx, cam.cy,
                            0.25, max_disp - 1.0, _paint_face(face, cam, x0, y0, x1, y1), x0, y0, x1, y1))
    return layers


def _view_polygon(face: Face, cam: Camera, height: int, width: int, z_near: float) -> np.ndarray | None:
    """The face's polygon in the left image, clipped to the image rectangle (None when outside)."""
    return _projected_in_box(face, cam, z_near, (0.0, float(width)), (0.0, float(height)))


def _polygon_area(pts: np.ndarray) -> float:
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * abs(float(x @ np.roll(y, -1) - y @ np.roll(x, -1)))


def _rect(origin, along, up, width: float, height: float) -> np.ndarray:
    """Corners of the rectangle ``origin + s along + t up``, s in [0, width], t in [0, height]."""
    o, a, u = (np.asarray(v, np.float64) for v in (origin, along, up))
    return np.array([o, o + width * a, o + width * a + height * u, o + height * u])


def _box_faces(rng: np.random.Generator, centre, size, yaw: float, texture_fn, texel: float,
               light=None) -> list[Face]:
    """The faces of a box (centre of its base, size (w, h, l) in metres, yaw about the vertical)
    that face the camera at the origin (back faces are culled: they are never visible)."""
    w, h, l = size
    c, s = math.cos(yaw), math.sin(yaw)
    ex = np.array([c, 0.0, -s]) * w / 2
    ez = np.array([s, 0.0, c]) * l / 2
    up = np.array([0.0, -h, 0.0])
    base = np.asarray(centre, np.float64)
    faces = []
    # (a corner of the face, its two edge vectors); the outward normal is checked against the camera.
    candidates = [
        (base - ex - ez, 2 * ex, up, -ez),  # rear (towards -z before yaw)
        (base - ex + ez, 2 * ex, up, ez),  # front
        (base - ex - ez, 2 * ez, up, -ex),  # left side
        (base + ex - ez, 2 * ez, up, ex),  # right side
        (base - ex - ez + up, 2 * ex, 2 * ez, up),  # top
    ]
    for corner, a, b, outward in candidates:
        centre_face = corner + a / 2 + b / 2
        if float(outward @ (-centre_face)) <= 0:  # faces away from the camera
            continue
        la, lb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
        corners = np.array([corner, corner + a, corner + a + b, corner + b])
        faces.append(Face(corners, texture_fn(rng, max(2, int(lb / texel)), max(2, int(la / texel))), texel, light))
    return faces


def _texel_grid(width_m: float, height_m: float, max_texels: int, min_texel: float = 0.01) -> tuple[float, int, int]:
    """Metres per texel, and the texture's height and width in texels, for a surface of this size."""
    texel = max(min_texel, math.sqrt(width_m * height_m / max_texels))
    return texel, max(2, int(math.ceil(height_m / texel))), max(2, int(math.ceil(width_m / texel)))


def _plane_texture(rng: np.random.Generator, width_m: float, height_m: float, max_texels: int = 160_000,
                   min_texel: float = 0.01, allow_flat: bool = True) -> tuple[np.ndarray, float]:
    """A generic texture (see :func:`make_texture`) for a surface of this size, and its metres per texel."""
    texel, th, tw = _texel_grid(width_m, height_m, max_texels, min_texel)
    return make_texture(rng, th, tw, allow_flat=allow_flat), texel


def _plain_texture(rng: np.random.Generator, width_m: float, height_m: float,
                   max_texels: int) -> tuple[np.ndarray, float]:
    """Paint or plaster (see :func:`_weak_texture`) for a surface of this size, and its metres per texel."""
    texel, th, tw = _texel_grid(width_m, height_m, max_texels)
    return _weak_texture(rng, th, tw), texel
