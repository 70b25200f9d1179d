"""A procedural stereo dataset: layered surfaces rendered exactly into both views.

Each scene is a background surface and a few dozen objects (ellipses, superellipses, star-shaped
blobs, rings, polygons, thin bars and wires). Every layer carries an analytic shape in left-image
coordinates, a smooth disparity field ``d(x, y)`` (a slanted plane plus optional curvature), and a
texture: a crop of a real single-view photograph shipped with scikit-image, or a procedural pattern
(fractal noise, stripes, checks, flat colour). Both views are point samples of the same continuous
scene, ordered by a z-buffer on disparity (larger disparity = nearer):

* left pixel ``(x, y)`` shows the nearest layer whose shape contains ``(x, y)``;
* right pixel ``(x_r, y)`` shows, for each layer, the surface point ``x_l`` solving
  ``x_l - d(x_l, y) = x_r`` (monotone in ``x_l`` because ``dd/dx < 1``), nearest first.

So ``right(x - d(x)) == left(x)`` at every left pixel that is visible in the right view, up to the
bilinear interpolation of the texture, and the occlusion mask is computed exactly (a left pixel is
occluded when a nearer layer covers its ray in the right view, or its match leaves the image).
Scenes are deterministic by ``(seed, index)``.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

# scikit-image's bundled single-view photographs and scans. Its stereo pair (motorcycle_*) is never
# used: stereo pairs are for evaluation only.
PHOTO_NAMES = ("astronaut", "coffee", "chelsea", "rocket", "camera", "brick", "grass", "gravel", "moon",
               "coins", "immunohistochemistry", "hubble_deep_field", "retina", "clock", "page", "text", "cell")


@functools.lru_cache(maxsize=1)
def photo_textures() -> tuple[np.ndarray, ...]:
    """The photographs as float32 RGB in [0, 255], longest side at most 640 px."""
    import skimage.data

    photos = []
    for name in PHOTO_NAMES:
        img = np.asarray(getattr(skimage.data, name)())
        if img.dtype == bool:
            img = img.astype(np.uint8) * 255
        if img.ndim == 2:
            img = np.repeat(img[..., None], 3, axis=2)
        img = img[..., :3].astype(np.float32)
        scale = 640 / max(img.shape[:2])
        if scale < 1:
            img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        photos.append(img)
    return tuple(photos)


# ------------------------------------------------------------------------------------------ shapes

@dataclass
class Shape:
    """An analytic region in left-image coordinates: ``contains(x, y)`` for float arrays."""

    kind: str
    cx: float
    cy: float
    angle: float
    params: dict

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        c, s = math.cos(self.angle), math.sin(self.angle)
        dx, dy = x - self.cx, y - self.cy
        u = c * dx + s * dy
        v = -s * dx + c * dy
        p = self.params
        if self.kind == "ellipse":
            return (u / p["a"]) ** 2 + (v / p["b"]) ** 2 < 1.0
        if self.kind == "superellipse":
            return np.abs(u / p["a"]) ** p["n"] + np.abs(v / p["b"]) ** p["n"] < 1.0
        if self.kind == "blob":
            rho = np.hypot(u, v)
            phi = np.arctan2(v, u)
            r = np.full_like(rho, p["r"])
            for k, amp, ph in zip(p["k"], p["amp"], p["phase"]):
                r = r + p["r"] * amp * np.cos(k * phi + ph)
            return rho < r
        if self.kind == "ring":
            rho = np.hypot(u / p["a"], v / p["b"])
            return (rho < 1.0) & (rho > p["inner"])
        if self.kind == "polygon":
            inside = np.ones(u.shape, dtype=bool)
            for nx, ny, off in p["halfplanes"]:
                inside &= nx * u + ny * v < off
            return inside
        if self.kind == "bar":
            return (np.abs(v) < p["w"] / 2) & (np.abs(u) < p["len"] / 2)
        if self.kind == "wire":
            return (np.abs(v - p["amp"] * np.sin(u / p["wavelength"] + p["phase"])) < p["w"] / 2) & (
                np.abs(u) < p["len"] / 2)
        if self.kind == "all":
            return np.ones(np.broadcast(x, y).shape, dtype=bool)
        raise ValueError(f"unknown shape {self.kind}")

    def radius(self) -> float:
        """A bound on the distance from the centre to any inside point."""
        p = self.params
        if self.kind in ("ellipse", "superellipse", "ring"):
            return max(p["a"], p["b"]) * (1.5 if self.kind == "superellipse" else 1.0)
        if self.kind == "blob":
            return p["r"] * (1 + sum(abs(a) for a in p["amp"]))
        if self.kind == "polygon":
            return p["r"] * 1.01
        if self.kind in ("bar", "wire"):
            return math.hypot(p["len"] / 2, p["w"] / 2 + p.get("amp", 0.0))
        return math.inf


@dataclass
class Layer:
    """One surface: shape, disparity field, texture and its bounding box (left coordinates)."""

    shape: Shape
    d0: float  # disparity at (dcx, dcy), pixels
    gx: float  # d slope along x (|gx| < 1 keeps the right-view mapping monotone)
    gy: float
    qx: float  # curvature terms
    qy: float
    dcx: float
    dcy: float
    dmin: float
    dmax: float
    texture: np.ndarray  # float32 [h, w, 3], pixel (0, 0) at left coords (x0, y0)
    x0: int
    y0: int
    x1: int  # exclusive
    y1: int

    # Texture resampling (a class-wide setting, not a field): bilinear, as every release has rendered.
    interpolation = cv2.INTER_LINEAR

    def covers(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Shape membership, restricted to the layer's box so that both views see one bounded surface."""
        inside_box = (x >= self.x0) & (x <= self.x1 - 1) & (y >= self.y0) & (y <= self.y1 - 1)
        return self.shape.contains(x, y) & inside_box

    def disparity(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        dx, dy = x - self.dcx, y - self.dcy
        d = self.d0 + self.gx * dx + self.gy * dy + self.qx * dx * dx + self.qy * dy * dy
        return np.clip(d, self.dmin, self.dmax)

    def sample_texture(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        mx = (x - self.x0).astype(np.float32)
        my = (y - self.y0).astype(np.float32)
        return cv2.remap(self.texture, mx, my, self.interpolation, borderMode=cv2.BORDER_REFLECT_101)

    def inverse_x(self, xr: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Left x of this surface seen at right-view x ``xr`` on integer rows ``y``.

        Returns ``(x_l, ok)``; ``ok`` is False where the ray misses the layer's box.
        """
        xs_row = np.arange(self.x0 - 1, self.x1 + 1, dtype=np.float64)
        rows = np.arange(self.y0, self.y1)
        xs = np.broadcast_to(xs_row, (rows.size, xs_row.size))
        xr_s = xs - self.disparity(xs, rows[:, None].astype(np.float64))  # increasing along each row
        # Stack the rows into one increasing sequence (row r shifted by r * span) so that a single
        # np.interp inverts every row at once.
        span = float(xr_s.max() - xr_s.min()) + 4.0
        offs = np.arange(rows.size)[:, None] * span
        flat_xr = (xr_s - xr_s[:, :1] + offs).ravel()
        r = np.clip(y.astype(np.int64) - self.y0, 0, rows.size - 1)
        lo, hi = xr_s[r, 0], xr_s[r, -1]
        ok = (y >= self.y0) & (y < self.y1) & (xr >= lo) & (xr <= hi)
        q = xr - xr_s[r, 0] + r * span
        xl = np.interp(q, flat_xr, xs.ravel())
        return xl, ok


# ----------------------------------------------------------------------------------------- textures

def _fractal_noise(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    out = np.zeros((h, w), np.float32)
    amp, total = 1.0, 0.0
    base = rng.uniform(2, 10)
    for octave in range(5):
        gh = max(2, int(h / max(1.0, (h / base) / 2 ** octave)))
        gw = max(2, int(gh * w / max(h, 1)))
        grid = rng.standard_normal((min(gh, h), min(gw, w))).astype(np.float32)
        out += amp * cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp *= rng.uniform(0.4, 0.7)
    out /= total
    return out


def _random_colour(rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(0, 255, 3).astype(np.float32)


def make_texture(rng: np.random.Generator, h: int, w: int, allow_flat: bool = True) -> np.ndarray:
    """A float32 RGB texture in [0, 255] of size h x w."""
    kinds = ["photo", "photo", "photo", "photo", "noise", "noise", "stripes", "checks", "gradient"]
    kind = rng.choice(kinds + (["flat"] if allow_flat else []))
    if kind == "photo":
        photo = photo_textures()[rng.integers(len(photo_textures()))]
        scale = rng.uniform(0.4, 2.5)
        ph, pw = photo.shape[:2]
        ch, cw = min(ph, max(2, int(h / scale))), min(pw, max(2, int(w / scale)))
        y = rng.integers(0, ph - ch + 1)
        x = rng.integers(0, pw - cw + 1)
        crop = photo[y:y + ch, x:x + cw]
        if rng.random() < 0.5:
            crop = crop[:, ::-1]
        interp = cv2.INTER_AREA if ch > h else cv2.INTER_LINEAR
        tex = cv2.resize(np.ascontiguousarray(crop), (w, h), interpolation=interp)
        if rng.random() < 0.3:  # recolour, so that grey scans also give colour
            tex = tex * rng.uniform(0.5, 1.3, 3).astype(np.float32)
    elif kind == "noise":
        n = _fractal_noise(rng, h, w)[..., None]
        c1, c2 = _random_colour(rng), _random_colour(rng)
        t = np.clip(0.5 + n * rng.uniform(0.5, 2.0), 0, 1)
        tex = c1 * (1 - t) + c2 * t
    elif kind in ("stripes", "checks"):
        period = rng.uniform(3, 40)
        ang = rng.uniform(0, np.pi)
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        a = np.sin((xx * np.cos(ang) + yy * np.sin(ang)) * 2 * np.pi / period)
        if kind == "checks":
            a = a * np.sin((-xx * np.sin(ang) + yy * np.cos(ang)) * 2 * np.pi / period)
        t = (np.tanh(a * rng.uniform(1, 6)) * 0.5 + 0.5)[..., None]
        tex = _random_colour(rng) * (1 - t) + _random_colour(rng) * t
    elif kind == "gradient":
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        ang = rng.uniform(0, 2 * np.pi)
        t = (xx * np.cos(ang) + yy * np.sin(ang))
        t = ((t - t.min()) / max(float(np.ptp(t)), 1.0))[..., None]
        tex = _random_colour(rng) * (1 - t) + _random_colour(rng) * t
    else:  # nearly textureless: a flat colour with faint noise
        tex = np.broadcast_to(_random_colour(rng), (h, w, 3)).astype(np.float32)
        tex = tex + rng.normal(0, rng.uniform(0.5, 3.0), (h, w, 1)).astype(np.float32)
    if rng.random() < 0.5:  # shading: a smooth illumination field
        shade = 1 + 0.25 * _fractal_noise(rng, h, w)[..., None]
        tex = tex * shade
    # Slight blur: camera optics, and it keeps bilinear resampling in the right view faithful.
    tex = cv2.GaussianBlur(np.ascontiguousarray(tex, dtype=np.float32), (0, 0), 0.6)
    return np.clip(tex, 0, 255).astype(np.float32)


# ------------------------------------------------------------------------------------------ scenes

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


def render(layers: list[Layer], height: int, width: int) -> dict[str, np.ndarray]:
    """Render both views of a scene.

    Returns:
        ``left``, ``right`` float32 [H, W, 3] in [0, 255]; ``disp`` / ``disp_right`` float32 [H, W];
        ``occluded`` bool [H, W]: left pixels not visible in the right view (covered, or out of view).
    """
    left = np.zeros((height, width, 3), np.float32)
    right = np.zeros((height, width, 3), np.float32)
    zl = np.full((height, width), -np.inf)
    zr = np.full((height, width), -np.inf)
    for layer in layers:
        xa, xb = max(0, layer.x0), min(width, layer.x1)
        ya, yb = layer.y0, layer.y1
        if xa < xb:
            xg = np.arange(xa, xb, dtype=np.float64)[None, :]
            yg = np.arange(ya, yb, dtype=np.float64)[:, None]
            xg, yg = np.broadcast_arrays(xg, yg)
            m = layer.covers(xg, yg)
            d = layer.disparity(xg, yg)
            front = m & (d > zl[ya:yb, xa:xb])
            if front.any():
                zl[ya:yb, xa:xb][front] = d[front]
                left[ya:yb, xa:xb][front] = layer.sample_texture(xg, yg)[front]
        # Right view: the layer's box shifts left by its disparity range.
        dmin = float(layer.disparity(np.array([layer.x0, layer.x1 - 1] * 2, float),
                                     np.array([layer.y0, layer.y0, layer.y1 - 1, layer.y1 - 1], float)).min())
        rxa = max(0, int(math.floor(layer.x0 - layer.dmax)) - 1)
        rxb = min(width, int(math.ceil(layer.x1 - min(dmin, layer.dmin))) + 2)
        if rxa >= rxb:
            continue
        xr = np.arange(rxa, rxb, dtype=np.float64)[None, :]
        yg = np.arange(ya, yb)[:, None]
        xr, yg = np.broadcast_arrays(xr, yg)
        xl, ok = layer.inverse_x(xr, yg)
        ok &= layer.covers(xl, yg.astype(np.float64))
        d = layer.disparity(xl, yg.astype(np.float64))
        front = ok & (d > zr[ya:yb, rxa:rxb])
        if front.any():
            zr[ya:yb, rxa:rxb][front] = d[front]
            right[ya:yb, rxa:rxb][front] = layer.sample_texture(xl, yg.astype(np.float64))[front]
    disp = zl.astype(np.float32)
    # Occlusion: a nearer layer covers the left pixel's ray in the right view, or the match leaves the image.
    xr_all = np.arange(width)[None, :] - disp
    occluded = xr_all < 0
    for layer in layers:  # a layer never occludes itself: its own points fail the "nearer" test below
        ya, yb = layer.y0, layer.y1
        sub_xr = xr_all[ya:yb]
        sub_d = disp[ya:yb]
        cand = (sub_d < layer.dmax) & ~occluded[ya:yb]
        if not cand.any():
            continue
        rows = np.broadcast_to(np.arange(ya, yb)[:, None], sub_xr.shape)
        xl, ok = layer.inverse_x(sub_xr[cand].astype(np.float64), rows[cand])
        ok &= layer.covers(xl, rows[cand].astype(np.float64))
        dm = layer.disparity(xl, rows[cand].astype(np.float64))
        hit = ok & (dm > sub_d[cand] + 1e-3)
        block = occluded[ya:yb]
        block[cand] = block[cand] | hit
    return {"left": left, "right": right, "disp": disp, "disp_right": zr.astype(np.float32), "occluded": occluded}


class SyntheticStereo:
    """Procedural stereo pairs with exact ground truth, generated on the fly.

    Args:
        num_samples: dataset length; sample ``i`` is a pure function of ``(seed, i)``.
        height, width: image size in pixels.
        max_disp: disparities fall in ``[0.25, max_disp - 1]``, spread over the whole range.
        seed: base seed (use disjoint seeds for training and validation).
        nonocc: ``valid`` also excludes pixels occluded in the right view.
        transform: optional ``transform(sample) -> sample``.
        num_objects: range of the number of objects per scene.
        far_background: probability of a background at 0.25-8 px (see :func:`random_scene`); 0, the
            default, renders exactly the scenes of earlier releases.

    Samples: ``left``, ``right`` (uint8 [H, W, 3]), ``disp`` (float32 [H, W], left view),
    ``disp_right`` (float32, right view), ``occluded`` (bool), ``valid`` (bool), ``name``.
    """

    def __init__(self, num_samples: int = 1000, height: int = 320, width: int = 736, max_disp: int = 192,
                 seed: int = 0, nonocc: bool = False, transform=None, num_objects: tuple[int, int] = (25, 70),
                 far_background: float = 0.0) -> None:
        if num_samples < 1 or height < 8 or width < 8 or max_disp < 4:
            raise ValueError(f"invalid synthetic dataset size: num_samples={num_samples}, "
                             f"{height}x{width}, max_disp={max_disp}")
        if not 0.0 <= far_background <= 1.0:
            raise ValueError(f"far_background must be a probability in [0, 1], got {far_background}")
        self.num_samples = num_samples
        self.height = height
        self.width = width
        self.max_disp = max_disp
        self.seed = seed
        self.nonocc = nonocc
        self.transform = transform
        self.num_objects = num_objects
        self.far_background = float(far_background)

    def __len__(self) -> int:
        return self.num_samples

    def __getitem__(self, index: int) -> dict:
        if not 0 <= index < self.num_samples:
            raise IndexError(f"index {index} out of range for {self.num_samples} samples")
        rng = np.random.default_rng([self.seed, index])
        layers = random_scene(rng, self.height, self.width, float(self.max_disp), self.num_objects,
                              self.far_background)
        out = render(layers, self.height, self.width)
        valid = np.isfinite(out["disp"]) & (out["disp"] > 0)
        if self.nonocc:
            valid &= ~out["occluded"]
        sample = {
            "left": np.clip(np.rint(out["left"]), 0, 255).astype(np.uint8),
            "right": np.clip(np.rint(out["right"]), 0, 255).astype(np.uint8),
            "disp": out["disp"],
            "disp_right": out["disp_right"],
            "occluded": out["occluded"],
            "valid": valid,
            "name": f"synthetic_{self.seed}_{index:06d}",
        }
        if self.transform is not None:
            sample = self.transform(sample)
        return sample
