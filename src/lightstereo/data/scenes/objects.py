"""The ``default`` scene family: a backdrop and a few dozen layered objects (ellipses, superellipses,
star-shaped blobs, rings, polygons, thin bars and wires) with slanted or curved disparity."""
from __future__ import annotations

import math

import numpy as np

from .rendering import Layer, Shape
from .textures import make_texture


def _random_shape(rng: np.random.Generator, cx: float, cy: float, size: float) -> Shape:
    kind = rng.choice(["ellipse", "superellipse", "blob", "blob", "polygon", "ring", "bar", "wire"],
                      p=[0.15, 0.15, 0.15, 0.1, 0.15, 0.08, 0.12, 0.1])
    angle = rng.uniform(0, np.pi)
    a = size * rng.uniform(0.5, 1.0)
    b = size * rng.uniform(0.2, 1.0)
    if kind == "ellipse":
        params = {"a": a, "b": b}
    elif kind == "superellipse":
        params = {"a": a, "b": b, "n": float(rng.choice([rng.uniform(0.6, 1.5), rng.uniform(2, 8)]))}
    elif kind == "blob":
        ks = rng.choice(np.arange(2, 9), size=3, replace=False)
        params = {"r": a, "k": [int(k) for k in ks], "amp": list(rng.uniform(0, 0.18, 3)),
                  "phase": list(rng.uniform(0, 2 * np.pi, 3))}
    elif kind == "ring":
        params = {"a": a, "b": b, "inner": rng.uniform(0.3, 0.85)}
    elif kind == "polygon":
        n = int(rng.integers(3, 9))
        r = a
        angles = np.sort(rng.uniform(0, 2 * np.pi, n))
        params = {"r": r, "halfplanes": [(math.cos(t), math.sin(t), r * rng.uniform(0.5, 1.0)) for t in angles]}
        # Random normals can leave the region unbounded: a square cap at radius r closes it.
        params["halfplanes"] += [(1.0, 0.0, r * 0.7), (-1.0, 0.0, r * 0.7), (0.0, 1.0, r * 0.7), (0.0, -1.0, r * 0.7)]
    elif kind == "bar":
        params = {"w": rng.uniform(1.0, 6.0), "len": size * rng.uniform(1.0, 4.0)}
    else:
        params = {"w": rng.uniform(1.0, 4.0), "len": size * rng.uniform(1.5, 4.0),
                  "amp": rng.uniform(0, size * 0.3), "wavelength": rng.uniform(5, 40), "phase": rng.uniform(0, 6.3)}
    return Shape(str(kind), cx, cy, angle, params)


def _sample_disparity(rng: np.random.Generator, max_disp: float) -> float:
    # Half uniform over the range, half favouring small disparities (most real scenes): the whole
    # requested range is covered either way.
    u = rng.uniform(0.01, 0.97)
    return float(max_disp * (u if rng.random() < 0.5 else u * u))


def _make_layer(rng: np.random.Generator, shape: Shape, d0: float, max_disp: float, height: int,
                width_ext: int, slope: float, curv: float) -> Layer | None:
    r = shape.radius()
    x0 = int(max(-2, math.floor(shape.cx - r) - 1))
    x1 = int(min(width_ext + 2, math.ceil(shape.cx + r) + 2))
    y0 = int(max(0, math.floor(shape.cy - r) - 1))
    y1 = int(min(height, math.ceil(shape.cy + r) + 2))
    if x1 - x0 < 2 or y1 - y0 < 1:
        return None
    half = max(x1 - x0, y1 - y0) / 2 + 1
    gx = rng.uniform(-slope, slope)
    gy = rng.uniform(-slope, slope)
    # Keep |dd/dx| <= 0.8 over the box so the right-view mapping stays monotone.
    qx_max = max(0.0, (0.8 - abs(gx)) / (2 * half))
    qx = rng.uniform(-1, 1) * min(curv, qx_max)
    qy = rng.uniform(-1, 1) * min(curv, 0.5 / (2 * half))
    tex = make_texture(rng, y1 - y0, x1 - x0)
    return Layer(shape, d0, gx, gy, qx, qy, shape.cx, shape.cy, 0.25, max_disp - 1.0, tex, x0, y0, x1, y1)


FAR_BACKGROUND_MAX_PX = 8.0  # a "far" background's disparity is drawn from [0.25, this]


def random_scene(rng: np.random.Generator, height: int, width: int, max_disp: float,
                 num_objects: tuple[int, int] = (25, 70), far_background: float = 0.0) -> list[Layer]:
    """Background first, then objects (drawing order is irrelevant: the z-buffer decides).

    ``far_background`` is the probability that the background sits at a disparity of 0.25 to
    ``FAR_BACKGROUND_MAX_PX`` px (sky, distant buildings). At 0 no random number is drawn for it, so
    scenes stay exactly those of earlier releases, whose draw puts only about one background in
    twelve below 4 px.
    """
    width_ext = width + int(max_disp) + 2  # scene content seen by the right camera only
    layers = []
    bg_shape = Shape("all", width_ext / 2, height / 2, 0.0, {})
    if far_background > 0 and rng.random() < far_background:
        bg_d = float(rng.uniform(0.25, min(FAR_BACKGROUND_MAX_PX, max_disp - 1.0)))
    else:
        bg_d = float(rng.uniform(0.5, 0.35 * max_disp)) if rng.random() < 0.8 else _sample_disparity(rng, max_disp)
    gy = rng.uniform(0, 0.3) * (max_disp * 0.5) / height if rng.random() < 0.4 else rng.uniform(-0.05, 0.05)
    bg = Layer(bg_shape, bg_d, rng.uniform(-0.05, 0.05), gy, 0.0, 0.0, width_ext / 2, height / 2, 0.25,
               max_disp - 1.0, make_texture(rng, height, width_ext + 4, allow_flat=False), -2, 0, width_ext + 2, height)
    layers.append(bg)
    n = int(rng.integers(*num_objects))
    for _ in range(n):
        # Log-uniform sizes from specks to surfaces half the image across.
        size = float(np.exp(rng.uniform(np.log(5), np.log(0.6 * min(height, width) + 6))))
        cx = rng.uniform(-0.1 * width, width_ext)
        cy = rng.uniform(-0.1 * height, 1.1 * height)
        shape = _random_shape(rng, cx, cy, size)
        # Objects stand in front of the background: a disparity between the background's there and the maximum.
        d_bg = float(bg.disparity(np.array([cx]), np.array([cy]))[0])
        d0 = d_bg + 1.0 + _sample_disparity(rng, max(1.0, max_disp - 2.0 - d_bg))
        layer = _make_layer(rng, shape, d0, max_disp, height, width_ext,
                            slope=float(rng.choice([0.02, 0.15, 0.4])), curv=float(rng.choice([0.0, 0.002, 0.01])))
        if layer is not None:
            layers.append(layer)
    return layers
