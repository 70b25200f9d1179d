"""Textures of the synthetic scenes: photographs (scikit-image's, and an optional folder of them) and
procedural patterns (fractal noise, stripes, checks, gradients, flat and weak paint)."""
from __future__ import annotations

import contextlib
import contextvars
import functools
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


def _weak_texture(rng: np.random.Generator, h: int, w: int, grey: bool = False) -> np.ndarray:
    """A nearly uniform paint or plaster: one colour, faint fractal noise, a few stains."""
    base = rng.uniform(120, 245) * np.ones(3, np.float32) if grey or rng.random() < 0.5 else rng.uniform(60, 240, 3)
    tex = np.broadcast_to(base.astype(np.float32), (h, w, 3)).copy()
    amp = rng.uniform(0.5, 6.0)
    tex += amp * _fractal_noise(rng, h, w)[..., None]
    tex += rng.normal(0, rng.uniform(0.3, 2.0), (h, w, 1)).astype(np.float32)
    return np.clip(tex, 0, 255).astype(np.float32)
