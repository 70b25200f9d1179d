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

import contextlib
import contextvars
import functools
import math
from dataclasses import dataclass
from pathlib import Path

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


PHOTO_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
PHOTO_MAX_SIDE = 640


@functools.lru_cache(maxsize=2)
def folder_photos(folder: str) -> tuple[np.ndarray, ...]:
    """The images of a folder (searched recursively, in sorted path order) as uint8 RGB, longest side at
    most ``PHOTO_MAX_SIDE`` px: the extra photographs of ``SyntheticStereo(photo_dir=...)``.

    Raises:
        ValueError: the folder does not exist, or holds no readable image.
    """
    root = Path(folder)
    if not root.is_dir():
        raise ValueError(f"photo_dir {folder!r} is not a folder "
                         "(scripts/prepare_textures.py makes one from a texture set)")
    photos = []
    for path in sorted(p for p in root.rglob("*") if p.suffix.lower() in PHOTO_SUFFIXES):
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is None or min(img.shape[:2]) < 8:
            continue
        scale = PHOTO_MAX_SIDE / max(img.shape[:2])
        if scale < 1:
            img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        photos.append(np.ascontiguousarray(img[..., ::-1]))
    if not photos:
        raise ValueError(f"photo_dir {folder!r} holds no readable image ({', '.join(PHOTO_SUFFIXES)})")
    return tuple(photos)


# The extra photographs and the share of photo textures drawn from them, while one sample is generated
# (SyntheticStereo.__getitem__ sets it); None: scikit-image's photographs only, as in earlier releases.
_EXTRA_PHOTOS: contextvars.ContextVar[tuple[tuple[np.ndarray, ...], float] | None] = \
    contextvars.ContextVar("lightstereo_extra_photos", default=None)


@contextlib.contextmanager
def _extra_photos(photos: tuple[np.ndarray, ...] | None, share: float):
    token = _EXTRA_PHOTOS.set(None if photos is None else (photos, share))
    try:
        yield
    finally:
        _EXTRA_PHOTOS.reset(token)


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
    extra = _EXTRA_PHOTOS.get()
    kinds = ["photo", "photo", "photo", "photo", "noise", "noise", "stripes", "checks", "gradient"]
    if extra is not None:  # with a folder of photographs, they are twice as common against the patterns
        kinds = ["photo"] * 4 + kinds
    kind = rng.choice(kinds + (["flat"] if allow_flat else []))
    if kind == "photo":
        pool = extra[0] if extra is not None and rng.random() < extra[1] else photo_textures()
        photo = pool[rng.integers(len(pool))]
        scale = rng.uniform(0.4, 2.5)
        ph, pw = photo.shape[:2]
        ch, cw = min(ph, max(2, int(h / scale))), min(pw, max(2, int(w / scale)))
        y = rng.integers(0, ph - ch + 1)
        x = rng.integers(0, pw - cw + 1)
        crop = photo[y:y + ch, x:x + cw]
        if rng.random() < 0.5:
            crop = crop[:, ::-1]
        interp = cv2.INTER_AREA if ch > h else cv2.INTER_LINEAR
        tex = cv2.resize(np.ascontiguousarray(crop), (w, h), interpolation=interp).astype(np.float32, copy=False)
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


# ------------------------------------------------------------------------- perspective scene families
#
# The driving and room families are built from planar convex polygons in camera coordinates (metres;
# x right, y down, z forward), projected by a pinhole camera. A plane n.P = h seen by a rectified pair of
# baseline B has disparity d(x, y) = B / h * (n_x (x - cx) + n_y (y - cy) + n_z f): affine in (x, y), so each
# polygon is one Layer with a slanted-plane disparity and the renderer's exact right view and occlusion
# mask carry over unchanged. Textures are painted in plane coordinates (perspective-correct), then stored
# in left-image coordinates like every other layer.

LAYOUTS = ("default", "driving", "room")
KITTI_WIDTH = 1242  # the driving family's ground disparity is quoted for a frame this wide
ROAD_DISP = (150.0, 200.0)  # the driving family's bottom-row disparity on a KITTI_WIDTH frame, by default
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


def _weak_texture(rng: np.random.Generator, h: int, w: int, grey: bool = False) -> np.ndarray:
    """A nearly uniform paint or plaster: one colour, faint fractal noise, a few stains."""
    base = rng.uniform(120, 245) * np.ones(3, np.float32) if grey or rng.random() < 0.5 else rng.uniform(60, 240, 3)
    tex = np.broadcast_to(base.astype(np.float32), (h, w, 3)).copy()
    amp = rng.uniform(0.5, 6.0)
    tex += amp * _fractal_noise(rng, h, w)[..., None]
    tex += rng.normal(0, rng.uniform(0.3, 2.0), (h, w, 1)).astype(np.float32)
    return np.clip(tex, 0, 255).astype(np.float32)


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


ROOM_GREY_SHARE = 0.35  # room samples rendered in grey levels (both views), as a monochrome camera sees
_FAMILY_STREAM = 0x1A4007  # third seed word of the stream that picks each sample's family
_NOISE_STREAM = 0x5E4501  # third seed word of the stream that draws sensor_noise


def _layout_weights(layout) -> dict[str, float]:
    """``layout`` as normalised ``{family: weight}`` (positive weights only, in ``LAYOUTS`` order)."""
    if isinstance(layout, str):
        if layout not in LAYOUTS:
            raise ValueError(f"unknown synthetic layout {layout!r} (known: {', '.join(LAYOUTS)})")
        return {layout: 1.0}
    if not hasattr(layout, "items"):
        raise ValueError(f"layout must be a family name or a mapping of families to weights, got {layout!r}")
    unknown = sorted(set(layout) - set(LAYOUTS))
    if unknown:
        raise ValueError(f"unknown synthetic layout {unknown[0]!r} (known: {', '.join(LAYOUTS)})")
    weights = {k: float(layout[k]) for k in LAYOUTS if k in layout}
    if any(not math.isfinite(w) or w < 0 for w in weights.values()) or sum(weights.values()) <= 0:
        raise ValueError(f"layout weights must be non-negative with a positive sum, got {dict(layout)}")
    total = sum(weights.values())
    return {k: w / total for k, w in weights.items() if w > 0}


def _grey(img: np.ndarray) -> np.ndarray:
    luma = img @ np.array([0.299, 0.587, 0.114], np.float32)
    return np.repeat(luma[..., None], 3, axis=2).astype(np.float32)


def _exposure_and_glare(rng: np.random.Generator, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Auto-exposure that differs between the views (bright ones saturate at 255), and sun glare.

    The glare is a source at infinity, so it sits at the same place in both views, with a strength that
    differs between the lenses. Ground truth is unchanged: these are photometric only.
    """
    h, w = left.shape[:2]
    gain = rng.uniform(0.7, 1.6)
    left = left * np.float32(gain)
    right = right * np.float32(gain * rng.uniform(0.85, 1.18))
    if rng.random() < 0.4:
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        gx, gy = rng.uniform(0, w), rng.uniform(-0.2 * h, 0.4 * h)
        radius = rng.uniform(0.05, 0.4) * w
        glow = np.exp(-((xx - gx) ** 2 + (yy - gy) ** 2) / (2 * radius * radius))[..., None]
        strength = rng.uniform(60, 220)
        left = left + np.float32(strength) * glow
        right = right + np.float32(strength * rng.uniform(0.7, 1.3)) * glow
    return np.clip(left, 0, 255), np.clip(right, 0, 255)


def _jpeg(image: np.ndarray, quality: int) -> np.ndarray:
    """``image`` (uint8 RGB) through OpenCV's JPEG encoder and decoder at ``quality``."""
    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(image[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("OpenCV could not encode a JPEG")
    return np.ascontiguousarray(cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1])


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
        layout: the scene family: ``"default"`` (layered objects over a backdrop, exactly the scenes of
            earlier releases), ``"driving"`` (:func:`driving_scene`, with exposure differences between
            the views, saturation and glare), ``"room"`` (:func:`room_scene`, a share rendered in grey
            levels), or a mapping of families to non-negative weights, e.g. ``{"default": 0.4,
            "driving": 0.35, "room": 0.25}``: each sample's family is then drawn from those ratios as a
            pure function of ``(seed, index)``. ``num_objects`` and ``far_background`` apply to the
            default family only.
        road_disp: the driving family's range of bottom-row disparity on a 1242-wide frame (see
            :func:`driving_scene`); the default ``(150, 200)`` renders exactly the driving scenes of
            earlier releases, ``(55, 80)`` has KITTI's geometry.
        weak_facades: the share of the driving family's buildings painted plain (one colour, faint
            noise: surfaces that only context can resolve); the default 0 renders exactly the driving
            scenes of earlier releases.
        right_dy: the right view moved down by this many pixels (bilinear; negative: up), as by an
            imperfect rectification: the left view and its ground truth are unchanged, ``disp_right``
            moves with the view. The default 0 renders exactly the pairs of earlier releases.
        right_tilt: the right view's shift also changes by this many pixels from the left edge to the
            right (:func:`lightstereo.rows.shift_rows`'s ``tilt``; the centre column moves by
            ``right_dy``), as a residual rotation between the views leaves them. Default 0.
        photo_dir: a folder of photographs of surfaces (any tree of PNG / JPEG / BMP / TIFF / WebP;
            ``scripts/prepare_textures.py`` makes one from game or PBR texture sets) that the photo
            textures of every family are also drawn from, in ``photo_share`` of the draws (and photo
            textures are then twice as common against the procedural patterns); None, the
            default, uses scikit-image's 17 photographs only and renders exactly the pairs of earlier
            releases. Never put a view of an evaluation scene in it.
        photo_share: the share of photo textures taken from ``photo_dir``.
        sensor_noise: the standard deviation, in grey levels, of Gaussian noise added to both views
            after rendering: one draw per pixel common to the three channels (a grey-level sensor's
            noise, and most of a colour camera's after demosaicing), independent between the views,
            from its own random stream (the scene is the one rendered without it). The default 0
            renders exactly the pairs of earlier releases.
        jpeg_quality: both views JPEG-compressed at this quality (1-100, OpenCV's encoder, 4:2:0) after
            the sensor noise, as a camera's MJPEG stream delivers them; None, the default, renders
            exactly the pairs of earlier releases.

    Samples: ``left``, ``right`` (uint8 [H, W, 3]), ``disp`` (float32 [H, W], left view),
    ``disp_right`` (float32, right view), ``occluded`` (bool), ``valid`` (bool), ``name``
    (``synthetic_<seed>_<index>`` for the default family, ``synthetic_<family>_<seed>_<index>`` otherwise).
    """

    def __init__(self, num_samples: int = 1000, height: int = 320, width: int = 736, max_disp: int = 192,
                 seed: int = 0, nonocc: bool = False, transform=None, num_objects: tuple[int, int] = (25, 70),
                 far_background: float = 0.0, layout: str | dict[str, float] = "default",
                 road_disp: tuple[float, float] = ROAD_DISP, weak_facades: float = 0.0,
                 right_dy: float = 0.0, right_tilt: float = 0.0, photo_dir: str | None = None,
                 photo_share: float = 0.5, sensor_noise: float = 0.0, jpeg_quality: int | None = None) -> None:
        if num_samples < 1 or height < 8 or width < 8 or max_disp < 4:
            raise ValueError(f"invalid synthetic dataset size: num_samples={num_samples}, "
                             f"{height}x{width}, max_disp={max_disp}")
        if not 0.0 <= far_background <= 1.0:
            raise ValueError(f"far_background must be a probability in [0, 1], got {far_background}")
        if len(road_disp) != 2 or not 0 < road_disp[0] <= road_disp[1]:
            raise ValueError(f"road_disp must be a range (low, high) with 0 < low <= high, got {road_disp}")
        if not 0.0 <= weak_facades <= 1.0:
            raise ValueError(f"weak_facades must be a probability in [0, 1], got {weak_facades}")
        if not (math.isfinite(right_dy) and abs(right_dy) < height / 4):
            raise ValueError(f"right_dy must be a finite shift of less than a quarter of the height, got {right_dy}")
        if not (math.isfinite(right_tilt) and abs(right_tilt) < height / 4):
            raise ValueError(f"right_tilt must be a finite tilt of less than a quarter of the height, got {right_tilt}")
        if not (math.isfinite(sensor_noise) and 0.0 <= sensor_noise <= 64.0):
            raise ValueError(f"sensor_noise must be a standard deviation in [0, 64] grey levels, got {sensor_noise}")
        self.num_samples = num_samples
        self.height = height
        self.width = width
        self.max_disp = max_disp
        self.seed = seed
        self.nonocc = nonocc
        self.transform = transform
        self.num_objects = num_objects
        self.far_background = float(far_background)
        self.layout_weights = _layout_weights(layout)
        self.layout = layout
        self.road_disp = (float(road_disp[0]), float(road_disp[1]))
        self.weak_facades = float(weak_facades)
        self.right_dy = float(right_dy)
        self.right_tilt = float(right_tilt)
        self.sensor_noise = float(sensor_noise)
        if jpeg_quality is not None and not (isinstance(jpeg_quality, int) and 1 <= jpeg_quality <= 100):
            raise ValueError(f"jpeg_quality must be an integer in [1, 100] (or None), got {jpeg_quality!r}")
        self.jpeg_quality = jpeg_quality
        if not 0.0 <= photo_share <= 1.0:
            raise ValueError(f"photo_share must be a probability in [0, 1], got {photo_share}")
        self.photo_dir = None if photo_dir is None else str(photo_dir)
        self.photo_share = float(photo_share)
        if self.photo_dir is not None:
            folder_photos(self.photo_dir)  # fail now, with the folder's name, not in a loader worker

    def __len__(self) -> int:
        return self.num_samples

    def family(self, index: int) -> str:
        """The scene family of sample ``index``: a pure function of ``(seed, index)``."""
        if len(self.layout_weights) == 1:
            return next(iter(self.layout_weights))
        # Its own random stream, so a mixed dataset's default samples are those of a default-only one.
        u = np.random.default_rng([self.seed, index, _FAMILY_STREAM]).random()
        total = 0.0
        for name, weight in self.layout_weights.items():
            total += weight
            if u < total:
                return name
        return name

    def __getitem__(self, index: int) -> dict:
        if not 0 <= index < self.num_samples:
            raise IndexError(f"index {index} out of range for {self.num_samples} samples")
        family = self.family(index)
        rng = np.random.default_rng([self.seed, index])
        photos = None if self.photo_dir is None else folder_photos(self.photo_dir)
        with _extra_photos(photos, self.photo_share):
            if family == "default":
                layers = random_scene(rng, self.height, self.width, float(self.max_disp), self.num_objects,
                                      self.far_background)
            elif family == "driving":
                layers, _ = driving_scene(rng, self.height, self.width, float(self.max_disp), self.road_disp,
                                          self.weak_facades)
            else:
                layers, _ = room_scene(rng, self.height, self.width, float(self.max_disp))
        out = render(layers, self.height, self.width)
        if family == "driving":
            out["left"], out["right"] = _exposure_and_glare(rng, out["left"], out["right"])
        elif family == "room" and rng.random() < ROOM_GREY_SHARE:
            out["left"], out["right"] = _grey(out["left"]), _grey(out["right"])
        if self.right_dy or self.right_tilt:
            from ..rows import shift_rows

            out["right"] = shift_rows(out["right"], self.right_dy, tilt=self.right_tilt)
            out["disp_right"] = shift_rows(out["disp_right"], self.right_dy, nearest=True, tilt=self.right_tilt)
        if self.sensor_noise:
            noise_rng = np.random.default_rng([self.seed, index, _NOISE_STREAM])
            for view in ("left", "right"):
                draw = noise_rng.standard_normal(out[view].shape[:2] + (1,), dtype=np.float32)
                out[view] = out[view] + np.float32(self.sensor_noise) * draw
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
            "name": (f"synthetic_{self.seed}_{index:06d}" if family == "default"
                     else f"synthetic_{family}_{self.seed}_{index:06d}"),
        }
        if self.jpeg_quality is not None:
            for view in ("left", "right"):
                sample[view] = _jpeg(sample[view], self.jpeg_quality)
        if self.transform is not None:
            sample = self.transform(sample)
        return sample
