"""The ``driving`` scene family: a street seen from a car (road with lanes, sky and skyline, facades,
fences, vehicles, poles, trees and wires), with a rig that can match KITTI's geometry."""
from __future__ import annotations

import cv2
import numpy as np

from .objects import _make_layer
from .perspective import (Camera, Face, _box_faces, _plain_texture, _plane_texture, _rect,
                          faces_to_layers)
from .rendering import Layer, Shape
from .textures import _fractal_noise, make_texture

KITTI_WIDTH = 1242  # the driving family's ground disparity is quoted for a frame this wide
ROAD_DISP = (150.0, 200.0)  # the driving family's bottom-row disparity on a KITTI_WIDTH frame, by default


def _asphalt(rng: np.random.Generator, width_m: float, length_m: float, texel: float,
             lane_x: list[float], dashed: list[bool], shadows: list[tuple[float, float, float, float]]) -> np.ndarray:
    """Road surface in plane coordinates (s: lateral from the left edge, t: forward), in [0, 255]."""
    tw, th = max(2, int(width_m / texel)), max(2, int(length_m / texel))
    grey = rng.uniform(55, 140)
    tint = np.array([1.0, 1.0, 1.0]) + rng.uniform(-0.06, 0.06, 3)
    tex = grey + rng.uniform(2, 12) * _fractal_noise(rng, th, tw)
    tex += rng.normal(0, rng.uniform(1, 5), (th, tw))  # aggregate grain
    tex = np.repeat(tex[..., None], 3, axis=2) * tint
    s = (np.arange(tw) + 0.5) * texel
    t = (np.arange(th) + 0.5) * texel
    paint = rng.uniform(170, 235)
    period, dash = rng.uniform(8, 15), rng.uniform(2, 4)
    phase = rng.uniform(0, period)
    for x, is_dashed in zip(lane_x, dashed):
        width = rng.uniform(0.1, 0.2)
        cols = np.abs(s - x) < width / 2
        rows = ((t + phase) % period < dash) if is_dashed else np.ones(th, bool)
        wear = 0.75 + 0.25 * rng.random()
        tex[np.ix_(rows, cols)] = tex[np.ix_(rows, cols)] * (1 - wear) + paint * wear
    # Soft shadows of what stands beside the road (trees, buildings) and under vehicles.
    light = np.ones((th, tw), np.float32)
    if rng.random() < 0.6:
        blotch = _fractal_noise(rng, th, tw)
        light *= np.where(blotch > rng.uniform(0.0, 0.6), rng.uniform(0.4, 0.7), 1.0).astype(np.float32)
    for s0, s1, t0, t1 in shadows:
        i0, i1 = max(0, int(t0 / texel)), min(th, int(t1 / texel) + 1)
        j0, j1 = max(0, int(s0 / texel)), min(tw, int(s1 / texel) + 1)
        light[i0:i1, j0:j1] *= rng.uniform(0.3, 0.55)
    light = cv2.GaussianBlur(light, (0, 0), max(0.5, 0.15 / texel))
    return np.clip(tex * light[..., None], 0, 255).astype(np.float32)


def _windows(rng: np.random.Generator, tex: np.ndarray, texel: float) -> np.ndarray:
    """Darken a grid of windows into a facade texture (rows of floors, columns of bays)."""
    th, tw = tex.shape[:2]
    floor_h, bay_w = rng.uniform(2.8, 3.6) / texel, rng.uniform(1.8, 4.0) / texel
    win_h, win_w = floor_h * rng.uniform(0.35, 0.6), bay_w * rng.uniform(0.3, 0.7)
    yy, xx = np.mgrid[0:th, 0:tw].astype(np.float32)
    inside = ((yy % floor_h) > (floor_h - win_h) / 2) & ((yy % floor_h) < (floor_h + win_h) / 2)
    inside &= ((xx % bay_w) > (bay_w - win_w) / 2) & ((xx % bay_w) < (bay_w + win_w) / 2)
    glass = rng.uniform(20, 90, 3).astype(np.float32)
    out = tex.copy()
    out[inside] = out[inside] * 0.25 + glass * 0.75
    return out


def _vehicles(rng: np.random.Generator, road_left: float, road_right: float, lane_w: float, n_lanes: int,
              cam_h: float, ground_half: float) -> tuple[list[tuple], list[tuple[float, float, float, float]]]:
    """Vehicles in lanes or parked at the kerb: ``(kind, centre, size, yaw)`` objects and their road shadows."""
    shadows: list[tuple[float, float, float, float]] = []
    objects: list[tuple] = []  # (kind, centre, size, yaw)
    for _ in range(int(rng.integers(0, 9))):
        z = float(np.exp(rng.uniform(np.log(4.0), np.log(70.0))))
        truck = rng.random() < 0.15
        w, h, l = (rng.uniform(2.3, 2.6), rng.uniform(2.8, 3.8), rng.uniform(6, 10)) if truck else \
            (rng.uniform(1.6, 2.0), rng.uniform(1.35, 1.9), rng.uniform(3.8, 5.0))
        if rng.random() < 0.7:
            x = road_left + (int(rng.integers(0, n_lanes)) + 0.5) * lane_w + rng.uniform(-0.4, 0.4)
        else:
            x = (road_left - w / 2 - 0.2) if rng.random() < 0.5 else (road_right + w / 2 + 0.2)
        if abs(x) < w / 2 + 0.3 and z < 8:  # not on the bonnet
            continue
        objects.append(("vehicle", (x, cam_h, z + l / 2), (w, h, l), rng.uniform(-0.08, 0.08)))
        shadows.append((x - w / 2 - 0.3 + ground_half, x + w / 2 + 0.3 + ground_half, z - 0.2, z + l + 0.3))
    return objects, shadows


def _roadside(rng: np.random.Generator, side: int, edge: float, cam: "Camera", cam_h: float, faces: list,
              objects: list, light, weak_facades: float = 0.0) -> None:
    """One side of the road (``side`` -1 left, 1 right of the road edge ``edge``): appends its faces and objects.

    ``weak_facades``: the probability that a building is plain paint or plaster (one colour, faint noise,
    its windows kept half the time) instead of a generic texture. At 0 no extra number is drawn, so the
    scenes are those of earlier releases.
    """
    kerb = edge + side * rng.uniform(1.5, 4.0)
    if rng.random() < 0.4:  # a fence or a low wall along the kerb
        z0 = rng.uniform(0.5, 15)
        fence_h = rng.uniform(0.6, 1.6)
        tex, texel = _plane_texture(rng, 60.0, fence_h, max_texels=60_000, allow_flat=False)
        faces.append(Face(_rect((kerb, cam_h, z0), (0, 0, 1), (0, -1, 0), 60.0, fence_h), tex, texel, light))
    z = rng.uniform(0.5, 12)
    while z < 150 and rng.random() < 0.93:  # a row of buildings with gaps and set-backs
        length = rng.uniform(8, 40)
        bh = rng.uniform(3, 25)
        x = kerb + side * rng.uniform(0.5, 6)
        plain = weak_facades > 0 and rng.random() < weak_facades
        if plain:
            tex, texel = _plain_texture(rng, length, bh, max_texels=80_000)
            if rng.random() < 0.5:
                tex = _windows(rng, tex, texel)
        else:
            tex, texel = _plane_texture(rng, length, bh, max_texels=80_000, allow_flat=False)
            if rng.random() < 0.7:
                tex = _windows(rng, tex, texel)
        faces.append(Face(_rect((x, cam_h, z), (0, 0, 1), (0, -1, 0), length, bh), tex, texel, light))
        depth = rng.uniform(5, 15)  # the end wall facing the camera
        if plain:
            tex, texel = _plain_texture(rng, depth, bh, max_texels=30_000)
        else:
            tex, texel = _plane_texture(rng, depth, bh, max_texels=30_000, allow_flat=False)
        faces.append(Face(_rect((x, cam_h, z), (side, 0, 0), (0, -1, 0), depth, bh), tex, texel, light))
        z += length + (rng.uniform(0, 12) if rng.random() < 0.5 else 0.0)
    pole_z = float(rng.uniform(3, 20))
    pole_tops = []
    while pole_z < 90:
        if rng.random() < 0.7:
            ph = rng.uniform(4, 9)
            objects.append(("pole", (kerb - side * rng.uniform(0.2, 1.0), cam_h, pole_z), (rng.uniform(0.12, 0.3), ph, 0.2), 0.0))
            pole_tops.append((objects[-1][1][0], cam_h - ph + 0.3, pole_z))
        elif rng.random() < 0.6:
            objects.append(("tree", (kerb - side * rng.uniform(0.3, 1.5), cam_h, pole_z), (rng.uniform(0.2, 0.5), rng.uniform(2, 4), 0.3), 0.0))
        pole_z += rng.uniform(8, 35)
    for (xa, ya, za), (xb, yb, zb) in zip(pole_tops[:-1], pole_tops[1:]):  # wires between poles
        thick = max(0.02, 1.3 * zb / cam.f)
        a = np.array([xa, ya, za])
        b = np.array([xb, yb, zb])
        faces.append(Face(np.array([a, b, b + [0, thick, 0], a + [0, thick, 0]]),
                          np.full((2, 2, 3), rng.uniform(10, 60), np.float32), 1.0, None))


def _skyline(rng: np.random.Generator, cam: "Camera", cam_h: float, width: int, max_disp: float,
             faces: list) -> float:
    """A skyline of flat blocks standing on the road at 0.5-2 px, appended to ``faces``; returns its depth."""
    z_sky = cam.f * cam.baseline / rng.uniform(0.5, 2.0)
    x = -z_sky * (cam.cx + 10) / cam.f
    x_end = z_sky * (width + max_disp + 10 - cam.cx) / cam.f
    while x < x_end:
        wdt = rng.uniform(0.05, 0.25) * z_sky
        bh = rng.uniform(0.0, 0.15) * z_sky
        tex, texel = _plane_texture(rng, wdt, max(bh, 1.0), max_texels=20_000)
        faces.append(Face(_rect((x, cam_h, z_sky), (1, 0, 0), (0, -1, 0), wdt * 1.01, cam_h + bh), tex, texel, None))
        x += wdt
    return z_sky


def driving_scene(rng: np.random.Generator, height: int, width: int, max_disp: float,
                  road_disp: tuple[float, float] = ROAD_DISP,
                  weak_facades: float = 0.0) -> tuple[list[Layer], Camera]:
    """A street seen from a car: road, sky, facades and fences, vehicles, poles, trees and wires.

    The camera looks along the road with no roll, so the road's disparity is ``B / h_cam * (y - cy)``:
    linear in the row below the horizon and constant along it. The baseline is set so that the bottom
    row reaches ``road_disp`` px (drawn uniformly in that range) on a frame ``KITTI_WIDTH`` pixels wide,
    scaled to ``width`` (and clamped to ``max_disp - 1`` like every layer). The default, 150-200 px, is
    a wide-baseline rig; KITTI's own (f 721 px, B 0.54 m, camera 1.65 m above the road, horizon near
    row 173 of 375) puts its bottom row near 65 px, and everything else in the frame scales with it.
    ``weak_facades`` is the share of plain painted buildings (see :func:`_roadside`).
    """
    cam = Camera(f=width * rng.uniform(0.5, 0.75), cx=width * rng.uniform(0.4, 0.6), cy=height * rng.uniform(0.28, 0.48))
    cam_h = rng.uniform(1.3, 1.9)
    bottom = rng.uniform(*road_disp) * width / KITTI_WIDTH
    cam.baseline = bottom * cam_h / (height - cam.cy)
    light = None
    faces: list[Face] = []
    # The road, with lanes; the camera drives in one of them.
    lane_w = rng.uniform(2.8, 3.7)
    n_lanes = int(rng.integers(1, 5))
    ego_lane = int(rng.integers(0, n_lanes))
    road_left = -(ego_lane + rng.uniform(0.3, 0.7)) * lane_w
    road_right = road_left + n_lanes * lane_w
    ground_half = 20.0  # painted half-width and length in metres; beyond, the texture repeats by reflection
    ground_texel = rng.uniform(0.05, 0.09)
    ground_len = 60.0
    lane_x = [road_left + k * lane_w + ground_half for k in range(n_lanes + 1)]
    dashed = [0 < k < n_lanes for k in range(n_lanes + 1)]
    objects, shadows = _vehicles(rng, road_left, road_right, lane_w, n_lanes, cam_h, ground_half)
    for side in (-1, 1):  # the sides of the road: fences, facades, poles and trees
        _roadside(rng, side, road_left if side < 0 else road_right, cam, cam_h, faces, objects, light,
                  weak_facades)
    for _ in range(int(rng.integers(0, 3))):  # wires across the road
        z = rng.uniform(8, 60)
        y = cam_h - rng.uniform(5, 9)
        thick = max(0.02, 1.3 * z / cam.f)
        faces.append(Face(_rect((-40, y, z), (1, 0, rng.uniform(-0.05, 0.05)), (0, 1, 0), 80.0, thick),
                          np.full((2, 2, 3), rng.uniform(10, 60), np.float32), 1.0, None))
    canopies = []
    for kind, centre, size, yaw in objects:
        if kind == "vehicle":
            colour = rng.uniform(20, 230, 3).astype(np.float32)

            def body(r, h, w, colour=colour):
                tex = colour * (1 + 0.08 * _fractal_noise(r, h, w)[..., None])
                tex[-max(1, int(h * r.uniform(0.25, 0.45))):] *= r.uniform(0.2, 0.5)  # windows on top (rows run upwards)
                return np.clip(tex, 0, 255).astype(np.float32)

            faces += _box_faces(rng, centre, size, yaw, body, 0.04, light)
        elif kind == "pole":
            faces += _box_faces(rng, centre, size, 0.0,
                                lambda r, h, w: make_texture(r, h, w), 0.03, light)
        else:  # a trunk and a canopy (a blob, fronto-parallel at the trunk's depth)
            faces += _box_faces(rng, centre, size, 0.0, lambda r, h, w: make_texture(r, h, w), 0.03, light)
            canopies.append((centre, rng.uniform(1.5, 3.5), size[1]))
    z_sky = _skyline(rng, cam, cam_h, width, max_disp, faces)  # 0.5-2 px; the sky behind it is at 0.25 px
    layers = []
    sky = _sky_texture(rng, height, width + int(max_disp) + 6)
    width_ext = width + int(max_disp) + 2
    layers.append(Layer(Shape("all", width_ext / 2, height / 2, 0.0, {}), 0.25, 0.0, 0.0, 0.0, 0.0, width_ext / 2,
                        height / 2, 0.25, max_disp - 1.0, sky, -2, 0, width_ext + 2, height))
    road_tex = _asphalt(rng, 2 * ground_half, ground_len, ground_texel, lane_x, dashed, shadows)
    z_far = 1.5 * z_sky  # the road runs on behind the skyline, so no sky shows below the horizon
    faces.insert(0, Face(_rect((-3 * z_far, cam_h, 0.0), (1, 0, 0), (0, 0, 1), 6 * z_far, z_far),
                         road_tex, ground_texel, None, origin=np.array([-ground_half, cam_h, 0.0])))
    layers += faces_to_layers(faces, cam, height, width, max_disp)
    for (x, y, z), radius, trunk_h in canopies:
        centre = cam.project(np.array([[x, y - trunk_h - radius * 0.6, z]]))[0]
        r_px = radius * cam.f / z
        shape = Shape("blob", float(centre[0]), float(centre[1]), rng.uniform(0, np.pi),
                      {"r": r_px, "k": [3, 5, 7], "amp": list(rng.uniform(0.05, 0.18, 3)),
                       "phase": list(rng.uniform(0, 2 * np.pi, 3))})
        d = cam.f * cam.baseline / z
        layer = _make_layer(rng, shape, d, max_disp, height, width_ext, slope=0.0, curv=0.0)
        if layer is not None:
            green = np.array([rng.uniform(20, 90), rng.uniform(60, 150), rng.uniform(10, 70)], np.float32)
            leaf = _fractal_noise(rng, *layer.texture.shape[:2])[..., None]
            layer.texture = np.clip(green * (1 + 0.6 * leaf), 0, 255).astype(np.float32)
            layers.append(layer)
    return layers, cam


def _sky_texture(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    top = np.array([rng.uniform(60, 150), rng.uniform(110, 190), rng.uniform(180, 255)], np.float32)
    if rng.random() < 0.35:  # overcast
        top = np.full(3, rng.uniform(150, 240), np.float32)
    bottom = np.clip(top + rng.uniform(20, 70), 0, 255)
    t = np.linspace(0, 1, h, dtype=np.float32)[:, None, None]
    tex = top * (1 - t) + bottom * t
    clouds = _fractal_noise(rng, h, w)[..., None]
    tex = tex + rng.uniform(0, 40) * np.clip(clouds, 0, None)
    return np.clip(np.broadcast_to(tex, (h, w, 3)), 0, 255).astype(np.float32)
