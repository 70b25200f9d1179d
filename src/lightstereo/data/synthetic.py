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

The renderer, textures and scene families live in :mod:`lightstereo.data.scenes`; this module holds the
dataset, :class:`SyntheticStereo`, and re-exports their public names.
"""
from __future__ import annotations

import math

import numpy as np

from .scenes.driving import KITTI_WIDTH, ROAD_DISP, driving_scene
from .scenes.objects import FAR_BACKGROUND_MAX_PX, random_scene
from .scenes.perspective import MAX_SLOPE_X, Camera, Face, faces_to_layers
from .scenes.photometric import _exposure_and_glare, _grey, _jpeg
from .scenes.rendering import Layer, Shape, render
from .scenes.room import room_scene
from .scenes.textures import (PHOTO_MAX_SIDE, PHOTO_NAMES, PHOTO_SUFFIXES, _extra_photos, folder_photos,
                              make_texture, photo_textures)

__all__ = [
    "FAR_BACKGROUND_MAX_PX", "KITTI_WIDTH", "LAYOUTS", "MAX_SLOPE_X", "PHOTO_MAX_SIDE", "PHOTO_NAMES",
    "PHOTO_SUFFIXES", "ROAD_DISP", "ROOM_GREY_SHARE", "Camera", "Face", "Layer", "Shape", "SyntheticStereo",
    "driving_scene", "faces_to_layers", "folder_photos", "make_texture", "photo_textures", "random_scene",
    "render", "room_scene",
]

LAYOUTS = ("default", "driving", "room")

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
            right (:func:`lightstereo.pipeline.rows.shift_rows`'s ``tilt``; the centre column moves by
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

    def __init__(self, num_samples: int = 1000, height: int = 320, width: int = 736, max_disp: int = 192, *,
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
            from ..pipeline.rows import shift_rows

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
