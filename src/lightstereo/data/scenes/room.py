"""The ``room`` scene family: a box-shaped room (floor, walls, ceiling) with doors, pictures and box
furniture, weakly textured surfaces under a point light."""
from __future__ import annotations

import math

import numpy as np

from .perspective import (Camera, Face, _box_faces, _face_disparity_coefficients, _polygon_area, _rect,
                          _view_polygon, faces_to_layers)
from .rendering import Layer, Shape
from .textures import _weak_texture, make_texture


def _doors(rng: np.random.Generator, walls: list, up: np.ndarray, world: list, weak, grey_walls: bool) -> None:
    """Up to two doors, each a leaf (closed, or open into the room) in a frame, appended to ``world``."""
    for _ in range(int(rng.integers(0, 3))):
        o, a, n_in, length = walls[int(rng.integers(len(walls)))]
        dw, dh = rng.uniform(0.75, 1.0), rng.uniform(1.95, 2.15)
        if length < dw + 0.5:
            continue
        s0 = rng.uniform(0.2, length - dw - 0.2)
        fw, proud = rng.uniform(0.05, 0.1), rng.uniform(0.01, 0.03)
        frame = lambda r, h, w: _weak_texture(r, h, w, grey=grey_walls) * np.float32(r.uniform(0.8, 1.05))
        base = o + s0 * a
        for corner, along, w_, h_ in ((base - fw * a, a, fw, dh + fw), (base + dw * a, a, fw, dh + fw),
                                      (base + dh * up, a, dw, fw)):
            world.append((_rect(corner + proud * n_in, along, up, w_, h_), frame, 0.01))
        opening = rng.uniform(0.0, 1.4) if rng.random() < 0.6 else 0.0
        if opening > 0:  # the doorway shows a dark room behind it
            dark = lambda r, h, w: _weak_texture(r, h, w) * np.float32(r.uniform(0.15, 0.4))
            world.append((_rect(base + 0.003 * n_in, a, up, dw, dh), dark, 0.03))
        leaf_dir = a * math.cos(opening) + n_in * math.sin(opening)
        leaf_tex = weak if rng.random() < 0.5 else (lambda r, h, w: make_texture(r, h, w, allow_flat=False))
        world.append((_rect(base + 0.006 * n_in, leaf_dir, up, dw, dh), leaf_tex, 0.01))


def _room_baseline(rng: np.random.Generator, faces: list, cam: "Camera", height: int, width: int,
                   max_disp: float) -> float:
    """The room's stereo baseline for a camera with unit baseline (``cam.baseline`` still 1)."""
    # Baseline: the nearest visible point at 30-95 % of the range, and no large surface near edge-on to
    # the right camera (small ones that would be, slivers seen at grazing angles, are dropped instead).
    max_d1, max_gx1 = 1e-6, 1e-6
    for face in faces:
        coeffs = _face_disparity_coefficients(face, cam)
        pts = _view_polygon(face, cam, height, width, 0.05) if coeffs is not None else None
        if pts is None:
            continue
        d = coeffs[0] + coeffs[1] * (pts[:, 0] - cam.cx) + coeffs[2] * (pts[:, 1] - cam.cy)
        max_d1 = max(max_d1, float(d.max()))
        if _polygon_area(pts) > 0.02 * height * width:
            max_gx1 = max(max_gx1, coeffs[1])
    target = rng.uniform(0.3, 0.95) * (max_disp - 1.0)
    return min(target / max_d1, 0.7 / max_gx1)


def room_scene(rng: np.random.Generator, height: int, width: int, max_disp: float) -> tuple[list[Layer], Camera]:
    """A room: floor, walls and ceiling of a box (Manhattan layout), doors with frames, box furniture.

    Surfaces are mostly large and weakly textured (paint, plaster) under a smooth point light. The
    baseline is chosen so that the nearest visible point reaches 30-95 % of ``max_disp`` while no
    surface comes near edge-on to the right camera.
    """
    cam = Camera(f=width * rng.uniform(0.45, 0.85), cx=width * rng.uniform(0.42, 0.58), cy=height * rng.uniform(0.42, 0.58))
    grey_walls = rng.random() < 0.3
    room_w, room_d, room_h = rng.uniform(2.5, 7.0), rng.uniform(3.0, 9.0), rng.uniform(2.3, 3.2)
    cam_y = rng.uniform(0.3, 1.7)  # camera height above the floor
    left = -rng.uniform(0.5, room_w - 0.8)
    right = left + room_w
    back = rng.uniform(1.5, room_d)
    front = back - room_d
    floor_y, ceil_y = cam_y, cam_y - room_h  # y points down
    yaw, pitch = rng.uniform(-0.6, 0.6), rng.uniform(-0.3, 0.15)
    cyaw, syaw, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    rot = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]]) @ np.array([[cyaw, 0, -syaw], [0, 1, 0], [syaw, 0, cyaw]])
    lamp = np.array([rng.uniform(left, right), ceil_y + 0.2, rng.uniform(front, back)])
    # Strength in units of the lamp's distance to the camera squared: about unit brightness around it.
    light = (rot @ lamp, rng.uniform(0.3, 1.0) * float(lamp @ lamp), rng.uniform(0.35, 0.8))
    world: list[tuple[np.ndarray, callable, float]] = []  # (corners in room coordinates, texture maker, texel)

    def weak(r, h, w):
        return _weak_texture(r, h, w, grey=grey_walls)

    def floor_tex(r, h, w):
        if r.random() < 0.5:
            return _weak_texture(r, h, w)
        return make_texture(r, h, w)

    m = 0.05  # faces overlap by this much at the room's edges, so that no pixel falls between two
    xs, ys, zs = (left - m, right + m), (ceil_y - m, floor_y + m), (front - m, back + m)
    room = [
        (_rect((xs[0], floor_y, zs[0]), (1, 0, 0), (0, 0, 1), xs[1] - xs[0], zs[1] - zs[0]), floor_tex, 0.02),
        (_rect((xs[0], ceil_y, zs[0]), (1, 0, 0), (0, 0, 1), xs[1] - xs[0], zs[1] - zs[0]), weak, 0.04),
        (_rect((xs[0], floor_y, back), (1, 0, 0), (0, -1, 0), xs[1] - xs[0], ys[1] - ys[0]), weak, 0.03),
        (_rect((xs[0], floor_y, front), (1, 0, 0), (0, -1, 0), xs[1] - xs[0], ys[1] - ys[0]), weak, 0.03),
        (_rect((left, floor_y, zs[0]), (0, 0, 1), (0, -1, 0), zs[1] - zs[0], ys[1] - ys[0]), weak, 0.03),
        (_rect((right, floor_y, zs[0]), (0, 0, 1), (0, -1, 0), zs[1] - zs[0], ys[1] - ys[0]), weak, 0.03),
    ]
    world += room
    walls = [  # (origin at floor level, along, inward normal, length)
        (np.array([left, floor_y, back]), np.array([1.0, 0, 0]), np.array([0, 0, -1.0]), room_w),
        (np.array([left, floor_y, front]), np.array([0, 0, 1.0]), np.array([1.0, 0, 0]), room_d),
        (np.array([right, floor_y, back]), np.array([0, 0, -1.0]), np.array([-1.0, 0, 0]), room_d),
        (np.array([right, floor_y, front]), np.array([-1.0, 0, 0]), np.array([0, 0, 1.0]), room_w),
    ]
    up = np.array([0, -1.0, 0])
    _doors(rng, walls, up, world, weak, grey_walls)
    for _ in range(int(rng.integers(0, 3))):  # pictures and posters
        o, a, n_in, length = walls[int(rng.integers(len(walls)))]
        pw, ph = rng.uniform(0.3, 1.2), rng.uniform(0.3, 1.0)
        if length < pw + 0.2:
            continue
        corner = o + rng.uniform(0.1, length - pw - 0.1) * a + rng.uniform(0.9, 1.6) * up + 0.01 * n_in
        world.append((_rect(corner, a, up, pw, ph), lambda r, h, w: make_texture(r, h, w, allow_flat=False), 0.004))
    boxes = []
    for _ in range(int(rng.integers(1, 7))):  # furniture: cupboards, beds, tables, shelves as boxes
        w, h, l = rng.uniform(0.3, 2.0), rng.uniform(0.3, 2.0), rng.uniform(0.3, 1.2)
        along_wall = rng.random() < 0.6
        byaw = float(rng.choice([0.0, np.pi / 2])) if along_wall else rng.uniform(0, np.pi)
        x = rng.uniform(left + 0.3, right - 0.3)
        z = rng.uniform(front + 0.3, back - 0.3)
        if along_wall:
            z = back - l / 2 - 0.02 if rng.random() < 0.5 else z
        if abs(x) < max(w, l) / 2 + 0.3 and abs(z) < max(w, l) / 2 + 0.3:  # the camera would be inside
            continue
        boxes.append(((x, floor_y, z), (w, h, l), byaw))
    faces: list[Face] = []
    tex_rng = rng
    for corners, maker, texel in world:
        cam_corners = corners @ rot.T
        la = float(np.linalg.norm(corners[1] - corners[0]))
        lb = float(np.linalg.norm(corners[-1] - corners[0]))
        n_tex = (la / texel) * (lb / texel)
        texel = max(texel, math.sqrt(la * lb / 200_000)) if n_tex > 200_000 else texel
        faces.append(Face(cam_corners, maker(tex_rng, max(2, int(lb / texel) + 1), max(2, int(la / texel) + 1)),
                          texel, light))
    for centre, size, byaw in boxes:
        furniture = weak if rng.random() < 0.5 else (lambda r, h, w: make_texture(r, h, w))
        texel = max(0.01, max(size) / 300)
        # The camera sits at the origin of the room's axes too, so back faces are culled there, then rotated.
        for face in _box_faces(rng, centre, size, byaw, furniture, texel, light):
            face.corners = face.corners @ rot.T
            faces.append(face)
    cam.baseline = _room_baseline(rng, faces, cam, height, width, max_disp)
    width_ext = width + int(max_disp) + 2
    backdrop = Layer(Shape("all", width_ext / 2, height / 2, 0.0, {}), 0.25, 0.0, 0.0, 0.0, 0.0, width_ext / 2,
                     height / 2, 0.25, max_disp - 1.0, np.zeros((height, width_ext + 4, 3), np.float32), -2, 0,
                     width_ext + 2, height)
    return [backdrop] + faces_to_layers(faces, cam, height, width, max_disp, z_near=0.05), cam
