"""Augmentation and preparation of stereo samples for training and evaluation.

Every transform maps a sample dict to a sample dict and takes the random generator explicitly:
``transform(sample, rng) -> sample`` with ``rng`` a :class:`numpy.random.Generator`. Nothing reads a
global random state, so a sample's augmentation is fixed by the seed it is given; training derives that
seed from ``(base seed, epoch, dataset index)`` with :func:`sample_seed`, which makes a run reproducible
and resumable whatever the number of data-loader workers.

Keys are handled by role, so extra keys stay consistent with the images:

* images: ``left``, ``right`` (H x W x 3 uint8 until :class:`ToTensor`),
* disparities: every key starting with ``disp`` (``disp``, ``disp_right``; float32 H x W, pixels),
  scaled with the image width,
* masks: any other bool H x W array (``valid``, ``nonocc``, ...), resampled with nearest neighbour,
* right-view keys (``right`` and keys ending in ``_right``) are the ones moved by :class:`VerticalJitter`.

Everything else (``name``, ``calib``, ...) passes through untouched; a geometric transform drops
a ``calib`` entry because the intrinsics no longer hold.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np
import torch

IMAGE_KEYS = ("left", "right")


def sample_seed(base_seed: int, epoch: int, index: int) -> int:
    """A 63-bit seed for one sample's augmentation, decorrelated across seeds, epochs and indices."""
    return int(np.random.SeedSequence([int(base_seed), int(epoch), int(index)]).generate_state(2, np.uint64)[0]
               >> np.uint64(1))


def as_generator(rng: np.random.Generator | int | None) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    return np.random.default_rng(rng)


def _spatial_size(sample: dict) -> tuple[int, int]:
    h, w = sample["left"].shape[:2]
    return int(h), int(w)


def _is_spatial(value, size: tuple[int, int]) -> bool:
    return isinstance(value, np.ndarray) and value.ndim >= 2 and tuple(value.shape[:2]) == size


def _is_disparity(key: str) -> bool:
    return key.startswith("disp")


def _is_right_view(key: str) -> bool:
    return key == "right" or key.endswith("_right")


def _check_pair(sample: dict) -> tuple[int, int]:
    for key in ("left", "right", "disp"):
        if key not in sample:
            raise ValueError(f"sample has no {key!r} entry (keys: {sorted(sample)})")
    size = _spatial_size(sample)
    if tuple(sample["right"].shape[:2]) != size or tuple(sample["disp"].shape[:2]) != size:
        raise ValueError(f"left {sample['left'].shape}, right {sample['right'].shape} and disp "
                         f"{sample['disp'].shape} must share their height and width")
    return size


class Compose:
    """Apply transforms in order, all drawing from one generator.

    Args:
        transforms: callables ``(sample, rng) -> sample``.
    """

    def __init__(self, transforms: Sequence) -> None:
        self.transforms = list(transforms)

    def __call__(self, sample: dict, rng: np.random.Generator | int | None = None) -> dict:
        rng = as_generator(rng)
        for t in self.transforms:
            sample = t(sample, rng)
        return sample

    def __repr__(self) -> str:
        inner = ", ".join(repr(t) for t in self.transforms)
        return f"Compose([{inner}])"


class RandomCrop:
    """Crop both views and every spatial key to ``size`` at one random position.

    A side smaller than the crop is first padded on the bottom/right: images with zeros, disparities
    with 0 and masks with False, so the padded pixels never count as ground truth.

    Args:
        size: ``(height, width)`` in pixels; the paper trains at 320 x 736.
    """

    def __init__(self, size: tuple[int, int] = (320, 736)) -> None:
        self.size = (int(size[0]), int(size[1]))
        if min(self.size) <= 0:
            raise ValueError(f"crop size must be positive, got {size}")

    def __call__(self, sample: dict, rng: np.random.Generator) -> dict:
        h, w = _check_pair(sample)
        ch, cw = self.size
        ph, pw = max(ch - h, 0), max(cw - w, 0)
        y0 = int(rng.integers(0, h + ph - ch + 1))
        x0 = int(rng.integers(0, w + pw - cw + 1))
        if (ph or pw) and "valid" not in sample:
            # Padded pixels must not be mistaken for ground truth even when no mask came with the sample.
            d = sample["disp"]
            sample = dict(sample, valid=np.isfinite(d) & (d > 0))
        out = {}
        for key, value in sample.items():
            if _is_spatial(value, (h, w)):
                if ph or pw:
                    pad = [(0, ph), (0, pw)] + [(0, 0)] * (value.ndim - 2)
                    value = np.pad(value, pad, mode="constant")
                value = np.ascontiguousarray(value[y0:y0 + ch, x0:x0 + cw])
            out[key] = value
        return out

    def __repr__(self) -> str:
        return f"RandomCrop(size={self.size})"


class PhotometricJitter:
    """Colour jitter: brightness, contrast, saturation, hue and gamma, per view.

    With probability ``asymmetric_prob`` the two views get independent parameters (real stereo rigs
    differ in exposure and white balance); otherwise both get the same ones.

    Args:
        brightness: factor drawn from ``[1 - b, 1 + b]``.
        contrast: factor drawn from ``[1 - c, 1 + c]`` around the mean grey level.
        saturation: factor drawn from ``[1 - s, 1 + s]`` around each pixel's grey level.
        hue: shift drawn from ``[-h, h]`` in fractions of a full turn (``h <= 0.5``).
        gamma: ``(low, high)`` exponent range applied to intensities in [0, 1].
        asymmetric_prob: probability of independent parameters for the two views.
        prob: probability of applying any jitter at all.
    """

    def __init__(self, brightness: float = 0.4, contrast: float = 0.4, saturation: float = 0.4,
                 hue: float = 0.5 / 3.14, gamma: tuple[float, float] = (0.8, 1.2), asymmetric_prob: float = 0.2,
                 prob: float = 1.0) -> None:
        if not 0 <= hue <= 0.5:
            raise ValueError(f"hue must be in [0, 0.5], got {hue}")
        if gamma[0] <= 0 or gamma[1] < gamma[0]:
            raise ValueError(f"gamma range must be positive and ordered, got {gamma}")
        self.brightness, self.contrast, self.saturation, self.hue = brightness, contrast, saturation, hue
        self.gamma = (float(gamma[0]), float(gamma[1]))
        self.asymmetric_prob = asymmetric_prob
        self.prob = prob

    def _draw(self, rng: np.random.Generator) -> dict:
        return {
            "order": rng.permutation(4),
            "brightness": rng.uniform(1 - self.brightness, 1 + self.brightness),
            "contrast": rng.uniform(1 - self.contrast, 1 + self.contrast),
            "saturation": rng.uniform(1 - self.saturation, 1 + self.saturation),
            "hue": rng.uniform(-self.hue, self.hue),
            "gamma": rng.uniform(*self.gamma),
        }

    @staticmethod
    def _apply(img: np.ndarray, p: dict) -> np.ndarray:
        x = img.astype(np.float32) / 255.0
        for op in p["order"]:
            if op == 0:
                x = x * p["brightness"]
            elif op == 1:
                mean = float((x @ np.array([0.299, 0.587, 0.114], np.float32)).mean())
                x = (x - mean) * p["contrast"] + mean
            elif op == 2:
                grey = (x @ np.array([0.299, 0.587, 0.114], np.float32))[..., None]
                x = (x - grey) * p["saturation"] + grey
            elif p["hue"] != 0.0:
                hsv = cv2.cvtColor(np.clip(x, 0, 1), cv2.COLOR_RGB2HSV)  # float input: H in degrees
                hsv[..., 0] = np.mod(hsv[..., 0] + 360.0 * p["hue"], 360.0)
                x = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
            x = np.clip(x, 0.0, 1.0)
        x = np.power(x, p["gamma"])
        return np.clip(np.rint(x * 255.0), 0, 255).astype(np.uint8)

    def __call__(self, sample: dict, rng: np.random.Generator) -> dict:
        if rng.random() >= self.prob:
            return sample
        asymmetric = rng.random() < self.asymmetric_prob
        p_left = self._draw(rng)
        p_right = self._draw(rng) if asymmetric else p_left
        out = dict(sample)
        out["left"] = self._apply(sample["left"], p_left)
        out["right"] = self._apply(sample["right"], p_right)
        return out

    def __repr__(self) -> str:
        return (f"PhotometricJitter(brightness={self.brightness}, contrast={self.contrast}, "
                f"saturation={self.saturation}, hue={self.hue}, gamma={self.gamma}, "
                f"asymmetric_prob={self.asymmetric_prob}, prob={self.prob})")


class RandomErase:
    """Fill random rectangles of the right image with its mean colour (occlusion-like patches).

    The left-view ground truth is unchanged: the network must infer those pixels from context,
    which is how the augmentation teaches robustness to occlusions.

    Args:
        prob: probability of erasing at all.
        max_patches: up to this many patches (at least one when erasing).
        size_range: ``(min, max)`` side length of a patch in pixels.
    """

    def __init__(self, prob: float = 0.5, max_patches: int = 2, size_range: tuple[int, int] = (50, 100)) -> None:
        if max_patches < 1 or size_range[0] < 1 or size_range[1] < size_range[0]:
            raise ValueError(f"invalid erase settings: max_patches={max_patches}, size_range={size_range}")
        self.prob, self.max_patches, self.size_range = prob, int(max_patches), (int(size_range[0]), int(size_range[1]))

    def __call__(self, sample: dict, rng: np.random.Generator) -> dict:
        if rng.random() >= self.prob:
            return sample
        right = sample["right"].copy()
        h, w = right.shape[:2]
        mean = right.reshape(-1, right.shape[-1]).mean(0)
        for _ in range(int(rng.integers(1, self.max_patches + 1))):
            ph = int(rng.integers(self.size_range[0], self.size_range[1] + 1))
            pw = int(rng.integers(self.size_range[0], self.size_range[1] + 1))
            y0 = int(rng.integers(0, max(h - ph, 0) + 1))
            x0 = int(rng.integers(0, max(w - pw, 0) + 1))
            right[y0:y0 + ph, x0:x0 + pw] = np.rint(mean).astype(right.dtype)
        out = dict(sample)
        out["right"] = right
        return out

    def __repr__(self) -> str:
        return f"RandomErase(prob={self.prob}, max_patches={self.max_patches}, size_range={self.size_range})"


class CameraEffects:
    """What a real camera pair adds to a rendered scene: lens blur, shading, sensor noise, JPEG.

    Rendered views are perfect point samples: a left pixel and its match have identical values. Real
    pairs never do, and a network trained only on perfect matches learns to trust exact equality.
    Applied in this order, each effect drawn afresh per sample:

    1. lens blur: a Gaussian of sigma ``s * u`` per view, ``s`` uniform in ``[0, blur]`` and ``u`` in
       ``[0.75, 1.25]`` drawn separately for each view (the two lenses are never focused alike);
    2. shading: a smooth gain field per view, ``1 - v r^2 + t . (x, y)``, with ``(x, y)`` in [-1, 1] across the image and
       ``r`` the distance from its centre (1 at the corners), vignetting ``v`` in ``[0, shading]`` and tilt ``t`` with
       components in ``[-shading / 2, shading / 2]``, independent between views (vignetting,
       view-dependent reflections);
    3. sensor noise: Poisson-Gaussian, standard deviation ``sqrt(read^2 + shot * I)`` in 8-bit levels
       for intensity ``I``, ``read`` uniform in ``[0, noise]`` and ``shot`` in ``[0, shot]``, shared by
       both views but with independent realisations per view; ``luma_share`` of its variance is one
       draw common to the three channels (a grey sensor's noise is all common; a colour camera's,
       after demosaicing, mostly), the rest independent per channel. A view whose channels are equal
       (a grey render) gets the common draw only when ``luma_share`` > 0, so it stays grey;
    4. JPEG: both views re-encoded at one quality drawn from ``jpeg_quality``.

    The geometry (disparities, masks) is untouched.

    Args:
        blur: largest blur sigma in pixels; ``blur_prob`` the probability of blurring.
        shading: largest vignetting strength; ``shading_prob`` the probability of shading.
        noise: largest read-noise standard deviation in 8-bit levels; ``shot``: largest shot-noise gain
            (variance per level of intensity); ``noise_prob`` the probability of adding noise.
        luma_share: the share of the noise variance common to the three channels, in [0, 1]; 0 (the
            default, as every recipe before stage 36) draws each channel independently.
        jpeg_quality: ``(low, high)`` JPEG quality range; ``jpeg_prob`` the probability of re-encoding.
    """

    def __init__(self, blur: float = 1.0, blur_prob: float = 0.5, shading: float = 0.15, shading_prob: float = 0.5,
                 noise: float = 3.0, shot: float = 0.05, noise_prob: float = 0.8,
                 jpeg_quality: tuple[int, int] = (60, 95), jpeg_prob: float = 0.2, luma_share: float = 0.0) -> None:
        for name, value in (("blur", blur), ("shading", shading), ("noise", noise), ("shot", shot)):
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"camera effect {name} must be a non-negative number, got {value}")
        for name, value in (("blur_prob", blur_prob), ("shading_prob", shading_prob), ("noise_prob", noise_prob),
                            ("jpeg_prob", jpeg_prob), ("luma_share", luma_share)):
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"camera effect {name} must be a probability in [0, 1], got {value}")
        if shading >= 1:
            raise ValueError(f"camera effect shading must be below 1 (it would darken corners to black), got {shading}")
        q = (int(jpeg_quality[0]), int(jpeg_quality[1]))
        if not 1 <= q[0] <= q[1] <= 100:
            raise ValueError(f"jpeg_quality must be an ordered range within [1, 100], got {jpeg_quality}")
        self.blur, self.blur_prob = float(blur), float(blur_prob)
        self.shading, self.shading_prob = float(shading), float(shading_prob)
        self.noise, self.shot, self.noise_prob = float(noise), float(shot), float(noise_prob)
        self.jpeg_quality, self.jpeg_prob = q, float(jpeg_prob)
        self.luma_share = float(luma_share)

    @staticmethod
    def _gain(h: int, w: int, vignette: float, tilt: tuple[float, float]) -> np.ndarray:
        y = (np.arange(h, dtype=np.float32) - (h - 1) / 2) / max(h / 2, 1)
        x = (np.arange(w, dtype=np.float32) - (w - 1) / 2) / max(w / 2, 1)
        r2 = (x[None, :] ** 2 + y[:, None] ** 2) / 2  # 1 at the corners
        return (1 - vignette * r2 + tilt[0] * x[None, :] + tilt[1] * y[:, None])[..., None]

    def __call__(self, sample: dict, rng: np.random.Generator) -> dict:
        views = [sample["left"].astype(np.float32), sample["right"].astype(np.float32)]
        h, w = views[0].shape[:2]
        if rng.random() < self.blur_prob and self.blur > 0:
            s = rng.uniform(0, self.blur)
            for i in range(2):
                sigma = s * rng.uniform(0.75, 1.25)
                if sigma > 0.05:
                    views[i] = cv2.GaussianBlur(views[i], (0, 0), sigma, borderType=cv2.BORDER_REFLECT_101)
        if rng.random() < self.shading_prob and self.shading > 0:
            for i in range(2):
                tilt = tuple(rng.uniform(-self.shading / 2, self.shading / 2, 2))
                views[i] = views[i] * self._gain(h, w, rng.uniform(0, self.shading), tilt)
        if rng.random() < self.noise_prob and (self.noise > 0 or self.shot > 0):
            read, shot = rng.uniform(0, self.noise), rng.uniform(0, self.shot)
            for i in range(2):
                std = np.sqrt(read ** 2 + shot * np.clip(views[i], 0, 255))
                if self.luma_share == 0.0:
                    views[i] = views[i] + std * rng.standard_normal(views[i].shape, dtype=np.float32)
                    continue
                common = rng.standard_normal(views[i].shape[:2] + (1,), dtype=np.float32)
                if (views[i] == views[i][..., :1]).all():  # a grey view: its noise is grey too
                    noise = common
                else:
                    noise = (math.sqrt(self.luma_share) * common + math.sqrt(1.0 - self.luma_share)
                             * rng.standard_normal(views[i].shape, dtype=np.float32))
                views[i] = views[i] + std * noise
        out = dict(sample)
        images = [np.clip(np.rint(v), 0, 255).astype(np.uint8) for v in views]
        if rng.random() < self.jpeg_prob:
            quality = int(rng.integers(self.jpeg_quality[0], self.jpeg_quality[1] + 1))
            for i in range(2):
                ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(images[i][..., ::-1]),
                                       [cv2.IMWRITE_JPEG_QUALITY, quality])
                if not ok:
                    raise RuntimeError("OpenCV could not encode a JPEG")
                images[i] = np.ascontiguousarray(cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1])
        out["left"], out["right"] = images
        return out

    def __repr__(self) -> str:
        return (f"CameraEffects(blur={self.blur}, blur_prob={self.blur_prob}, shading={self.shading}, "
                f"shading_prob={self.shading_prob}, noise={self.noise}, shot={self.shot}, "
                f"noise_prob={self.noise_prob}, jpeg_quality={self.jpeg_quality}, jpeg_prob={self.jpeg_prob}, "
                f"luma_share={self.luma_share})")


def _resample_nearest(value: np.ndarray, out_size: tuple[int, int]) -> np.ndarray:
    """Nearest-neighbour resize by pixel centres; exact for masks and for disparity values."""
    h, w = value.shape[:2]
    oh, ow = out_size
    ys = np.clip(np.floor((np.arange(oh) + 0.5) * h / oh).astype(np.int64), 0, h - 1)
    xs = np.clip(np.floor((np.arange(ow) + 0.5) * w / ow).astype(np.int64), 0, w - 1)
    return np.ascontiguousarray(value[ys][:, xs])


def _resample_masked_linear(disp: np.ndarray, valid: np.ndarray, out_size: tuple[int, int]):
    """Bilinear where all four source neighbours are valid, nearest (if valid) elsewhere.

    Plain bilinear resizing would average ground truth with invalid zeros; this keeps invalid pixels
    out of every interpolated value.
    """
    oh, ow = out_size
    vf = valid.astype(np.float32)
    lin = cv2.resize(np.where(valid, disp, 0).astype(np.float32), (ow, oh), interpolation=cv2.INTER_LINEAR)
    weight = cv2.resize(vf, (ow, oh), interpolation=cv2.INTER_LINEAR)
    # cv2's linear weights sum to one; "all neighbours valid" is a weight of (numerically) one.
    full = weight > 1 - 1e-4
    near_d = _resample_nearest(disp, out_size)
    near_v = _resample_nearest(valid, out_size)
    out = np.where(full, lin, near_d).astype(np.float32)
    return out, full | near_v


def _resize_sample(sample: dict, out_size: tuple[int, int], resize_image, disp_mode: str = "nearest") -> dict:
    """Every spatial key of ``sample`` at ``out_size``: the views with ``resize_image``, disparities by
    nearest pixel centre (or ``"masked_linear"``) times the horizontal factor, masks by nearest."""
    h, w = _spatial_size(sample)
    oh, ow = out_size
    fx = np.float32(ow / w)  # the factor actually applied to x coordinates, after rounding the width
    out = {}
    valid = sample.get("valid")
    for key, value in sample.items():
        if not _is_spatial(value, (h, w)):
            if key != "calib":
                out[key] = value
            continue
        if key in IMAGE_KEYS:
            out[key] = resize_image(value)
        elif _is_disparity(key) and value.dtype != bool:
            if disp_mode == "masked_linear" and key == "disp" and valid is not None:
                d, v = _resample_masked_linear(value, valid, (oh, ow))
                out[key] = d * fx
                out["_valid_scaled"] = v
            else:
                out[key] = _resample_nearest(value, (oh, ow)) * fx
        else:
            out[key] = _resample_nearest(value, (oh, ow))
    if "_valid_scaled" in out:
        out["valid"] = out.pop("_valid_scaled")
    return out


class RandomScale:
    """Resize the pair by a random factor; disparities are multiplied by the horizontal factor.

    The factor is ``2 ** u`` with ``u`` uniform in ``[min_log2, max_log2]``; with ``stretch`` the two
    axes additionally differ by ``2 ** v``, ``v`` uniform in ``[-stretch, stretch]``. Images are resized
    bilinearly; disparities with ``disp_mode``: ``"nearest"`` (ground-truth values are never blended
    across depth edges) or ``"masked_linear"`` (bilinear where all four neighbours are valid).

    Args:
        min_log2, max_log2: log2 range of the scale factor.
        stretch: log2 range of the extra x/y aspect change (0 for isotropic).
        prob: probability of scaling at all.
        min_size: ``(height, width)`` the result must not fall below (e.g. the crop size).
        disp_mode: ``"nearest"`` or ``"masked_linear"``.
    """

    def __init__(self, min_log2: float = -0.2, max_log2: float = 0.4, stretch: float = 0.0, prob: float = 1.0,
                 min_size: tuple[int, int] | None = None, disp_mode: str = "nearest") -> None:
        if max_log2 < min_log2:
            raise ValueError(f"scale range is empty: [{min_log2}, {max_log2}]")
        if disp_mode not in ("nearest", "masked_linear"):
            raise ValueError(f"disp_mode must be 'nearest' or 'masked_linear', got {disp_mode!r}")
        self.min_log2, self.max_log2, self.stretch, self.prob = min_log2, max_log2, stretch, prob
        self.min_size = None if min_size is None else (int(min_size[0]), int(min_size[1]))
        self.disp_mode = disp_mode

    def __call__(self, sample: dict, rng: np.random.Generator) -> dict:
        h, w = _check_pair(sample)
        if rng.random() >= self.prob:
            return sample
        scale = 2.0 ** rng.uniform(self.min_log2, self.max_log2)
        aspect = 2.0 ** rng.uniform(-self.stretch, self.stretch) if self.stretch > 0 else 1.0
        sx, sy = scale * math.sqrt(aspect), scale / math.sqrt(aspect)
        if self.min_size is not None:
            # Never shrink below the crop: a padded crop would waste most of the batch.
            sy = max(sy, (self.min_size[0] + 0.5) / h)
            sx = max(sx, (self.min_size[1] + 0.5) / w)
        oh, ow = max(int(round(h * sy)), 1), max(int(round(w * sx)), 1)
        if (oh, ow) == (h, w):
            return sample
        return _resize_sample(sample, (oh, ow), lambda v: cv2.resize(v, (ow, oh), interpolation=cv2.INTER_LINEAR),
                              self.disp_mode)

    def __repr__(self) -> str:
        return (f"RandomScale(min_log2={self.min_log2}, max_log2={self.max_log2}, stretch={self.stretch}, "
                f"prob={self.prob}, min_size={self.min_size}, disp_mode={self.disp_mode!r})")


class VerticalJitter:
    """Shift the right view (and right-view keys) vertically by a small sub-pixel amount.

    Real rectification is imperfect by a pixel or two; training on slightly misaligned rows makes the
    network tolerant of it. A residual rotation between the views moves the rows by an amount that
    changes across the image, which no single shift (``lightstereo predict --rows fix``) undoes;
    ``max_tilt`` trains on that too. The left-view ground truth is untouched: the views are moved
    along the columns only, so no disparity changes.

    Args:
        max_shift: shift drawn from ``[-max_shift, max_shift]`` pixels.
        prob: probability of shifting.
        max_tilt: the shift's change from the left edge to the right edge, drawn from
            ``[-max_tilt, max_tilt]`` pixels (the rows tilt by that much across the width, the centre
            column moves by the shift). 0 (the default) shifts every column alike.
    """

    def __init__(self, max_shift: float = 2.0, prob: float = 0.5, max_tilt: float = 0.0) -> None:
        if max_shift < 0 or max_tilt < 0 or not 0 <= prob <= 1:
            raise ValueError(f"vertical_jitter needs max_shift >= 0, max_tilt >= 0 and prob in [0, 1], got "
                             f"max_shift={max_shift}, max_tilt={max_tilt}, prob={prob}")
        self.max_shift, self.prob, self.max_tilt = float(max_shift), prob, float(max_tilt)

    def __call__(self, sample: dict, rng: np.random.Generator) -> dict:
        h, w = _check_pair(sample)
        if rng.random() >= self.prob:
            return sample
        dy = rng.uniform(-self.max_shift, self.max_shift)
        tilt = rng.uniform(-self.max_tilt, self.max_tilt) if self.max_tilt > 0 else 0.0
        from ..pipeline.rows import shift_rows

        # Row y of column x comes down to y + dy + tilt * (x / (w - 1) - 1/2). Masks mark nothing in
        # the rows moved in; images and maps repeat their edge there.
        out = dict(sample)
        for key, value in sample.items():
            if _is_right_view(key) and _is_spatial(value, (h, w)):
                if value.dtype == bool:
                    out[key] = shift_rows(value.astype(np.uint8), dy, nearest=True, tilt=tilt, fill=0).astype(bool)
                else:
                    out[key] = shift_rows(value, dy, nearest=key not in IMAGE_KEYS, tilt=tilt)
        return out

    def __repr__(self) -> str:
        tilt = f", max_tilt={self.max_tilt}" if self.max_tilt else ""
        return f"VerticalJitter(max_shift={self.max_shift}, prob={self.prob}{tilt})"


class ToTensor:
    """Images to ImageNet-normalised float tensors ``[3, H, W]``; arrays to tensors.

    ``disp`` becomes float32 ``[H, W]``; ``valid`` (created from ``disp > 0`` and finite when absent)
    becomes bool ``[H, W]``; other arrays are converted as they are.

    Args:
        mean, std: per-channel statistics for RGB in [0, 1] (default: ImageNet's, as the backbone expects).
    """

    def __init__(self, mean: Sequence[float] | None = None, std: Sequence[float] | None = None) -> None:
        from ..models.lightstereo import IMAGENET_MEAN, IMAGENET_STD

        self.mean = torch.tensor(mean if mean is not None else IMAGENET_MEAN, dtype=torch.float32).view(3, 1, 1)
        self.std = torch.tensor(std if std is not None else IMAGENET_STD, dtype=torch.float32).view(3, 1, 1)

    def __call__(self, sample: dict, rng: np.random.Generator | None = None) -> dict:
        out = {}
        for key, value in sample.items():
            if key in IMAGE_KEYS and isinstance(value, np.ndarray):
                img = torch.from_numpy(np.ascontiguousarray(value)).permute(2, 0, 1).float() / 255.0
                out[key] = (img - self.mean) / self.std
            elif isinstance(value, np.ndarray) and value.dtype != object:
                arr = np.ascontiguousarray(value)
                out[key] = torch.from_numpy(arr.astype(np.float32) if arr.dtype == np.float64 else arr)
            else:
                out[key] = value
        if "valid" not in out and isinstance(out.get("disp"), torch.Tensor):
            d = out["disp"]
            out["valid"] = torch.isfinite(d) & (d > 0)
        return out

    def __repr__(self) -> str:
        return "ToTensor()"


class PadToMultiple:
    """Pad tensors ``[..., H, W]`` so H and W are multiples of ``multiple``; record the pad.

    Images are replicate-padded (as :func:`lightstereo.padding.pad_to_multiple` does at inference),
    disparities with 0 and masks with False. The pad is stored as ``sample["pad"]``, an int64 tensor
    ``[top, bottom, left, right]``; ``lightstereo.padding.Padding(*sample["pad"].tolist()).crop(x)``
    undoes it.
    """

    def __init__(self, multiple: int = 32) -> None:
        self.multiple = int(multiple)

    def __call__(self, sample: dict, rng: np.random.Generator | None = None) -> dict:
        import torch.nn.functional as F

        from ..padding import pad_to_multiple

        left = sample["left"]
        if not isinstance(left, torch.Tensor):
            raise ValueError("PadToMultiple works on tensors: apply ToTensor first")
        h, w = left.shape[-2:]
        out = {}
        pad = None
        for key, value in sample.items():
            if isinstance(value, torch.Tensor) and value.dim() >= 2 and tuple(value.shape[-2:]) == (h, w):
                if key in IMAGE_KEYS:
                    out[key], pad = pad_to_multiple(value, self.multiple)
                else:
                    ph, pw = (-h) % self.multiple, (-w) % self.multiple
                    if value.dtype == torch.bool:
                        out[key] = F.pad(value.to(torch.uint8), (0, pw, ph, 0)).bool()
                    else:
                        out[key] = F.pad(value, (0, pw, ph, 0))
            else:
                out[key] = value
        if pad is None:
            _, pad = pad_to_multiple(left[..., :1, :, :] if left.dim() == 3 else left, self.multiple)
        out["pad"] = torch.tensor([pad.top, pad.bottom, pad.left, pad.right], dtype=torch.int64)
        return out

    def __repr__(self) -> str:
        return f"PadToMultiple({self.multiple})"


class Upsample:
    """Upsample the crop the way ``scale="auto"`` upsamples a small frame before the network sees it.

    With probability ``prob`` the pair is resized by ``2 ** u``, ``u`` uniform in
    ``[log2 factor[0], log2 factor[1]]``, with the predictor's interpolation (cubic for the images;
    disparities and masks by nearest pixel centre, disparities times the horizontal factor), then
    cropped back to its size at a random position. Placed after the camera effects: a camera's noise,
    blur and compression are at its own resolution, and upsampling smooths them as it does at
    inference. Disparities above ``max_disp`` after the resize are marked invalid.

    Args:
        factor: ``(low, high)`` range of the factor, both >= 1.
        prob: probability of upsampling at all.
        max_disp: the largest valid disparity after upsampling (None: no limit).
    """

    def __init__(self, factor: Sequence[float] = (1.4, 2.0), prob: float = 1.0, max_disp: float | None = None) -> None:
        lo, hi = (float(f) for f in factor)
        if not 1.0 <= lo <= hi:
            raise ValueError(f"upsample factor must be a range [low, high] with 1 <= low <= high, got {factor}")
        if not 0.0 <= prob <= 1.0:
            raise ValueError(f"upsample prob must be in [0, 1], got {prob}")
        self.factor, self.prob = (lo, hi), float(prob)
        self.max_disp = None if max_disp is None else float(max_disp)

    def __call__(self, sample: dict, rng: np.random.Generator) -> dict:
        h, w = _check_pair(sample)
        if rng.random() >= self.prob:
            return sample
        f = 2.0 ** rng.uniform(math.log2(self.factor[0]), math.log2(self.factor[1]))
        oh, ow = max(int(round(h * f)), h), max(int(round(w * f)), w)
        if (oh, ow) == (h, w):
            return sample
        if "valid" not in sample:
            d = sample["disp"]
            sample = dict(sample, valid=np.isfinite(d) & (d > 0))

        def cubic(v: np.ndarray) -> np.ndarray:  # as the predictor resizes (lightstereo.predict._resize)
            big = cv2.resize(v.astype(np.float32), (ow, oh), interpolation=cv2.INTER_CUBIC)
            return np.clip(np.rint(big), 0, 255).astype(np.uint8) if v.dtype == np.uint8 else big

        out = RandomCrop((h, w))(_resize_sample(sample, (oh, ow), cubic), rng)
        if self.max_disp is not None:
            out["valid"] = out["valid"] & (out["disp"] <= self.max_disp)
        return out

    def __repr__(self) -> str:
        return f"Upsample(factor={self.factor}, prob={self.prob}, max_disp={self.max_disp})"


class Denoise:
    """Smooth the pair as ``denoise="auto"`` smooths it before the network sees it.

    With probability ``prob`` the pair meets ``predict``'s two noise gates: the left view's own
    estimate (:func:`lightstereo.predict.noise_statistics`) and, when that does not gate, the
    estimate between the views (:func:`lightstereo.predict.residual_noise`), read with the true
    disparity where ``predict`` reads its first pass's. A gated pair has both views smoothed
    within their edges for the gate's noise (:func:`lightstereo.predict.denoise_views`), as
    ``predict`` would; any other pair is left as it is. Placed after the camera effects, so that
    the network trains on noisy plain surfaces as ``predict`` shows them to it. The views become
    float32 in [0, 255] (the smoothing is not rounded to 8 bits, as ``predict`` does not round it).

    Args:
        prob: probability of reading the gates at all.
    """

    def __init__(self, prob: float = 1.0) -> None:
        if not 0.0 <= prob <= 1.0:
            raise ValueError(f"denoise prob must be in [0, 1], got {prob}")
        self.prob = float(prob)

    def __call__(self, sample: dict, rng: np.random.Generator) -> dict:
        from ..pipeline.denoise import between_noise_gate, denoise_views, left_noise_gate

        if rng.random() >= self.prob:
            return sample
        left, right = (np.asarray(sample[k], dtype=np.float32) / np.float32(255.0) for k in IMAGE_KEYS)
        noise = left_noise_gate(left)
        if not noise:
            disp = np.asarray(sample["disp"], dtype=np.float32)
            valid = np.isfinite(disp) & (disp > 0)
            if "valid" in sample:
                valid &= np.asarray(sample["valid"], dtype=bool)
            noise = between_noise_gate(left, right, np.where(valid, disp, np.float32(np.nan)))
        if not noise:
            return sample
        smooth = denoise_views(left, right, noise)
        return dict(sample, left=smooth[0] * np.float32(255.0), right=smooth[1] * np.float32(255.0))

    def __repr__(self) -> str:
        return f"Denoise(prob={self.prob})"


def build_transforms(crop: tuple[int, int] | None = (320, 736), *, color_jitter: dict | bool | None = None,
                     erase: dict | bool | None = None, scale: dict | bool | None = None,
                     vertical_jitter: dict | bool | None = None, camera: dict | bool | None = None,
                     upsample: dict | bool | None = None, denoise: dict | bool | None = None,
                     pad_multiple: int = 32) -> Compose:
    """The training pipeline from a recipe's ``augment`` section.

    Order: photometric jitter and erasing on the full image, then scaling, then cropping, vertical
    jitter, camera effects (on the crop, as a sensor sees it), smoothing of noisy plain pairs (as
    ``denoise="auto"`` does), upsampling (as ``scale="auto"`` does), normalisation, padding. Each
    optional stage is off when None/False, on with its defaults when True, or configured by a dict
    of its keyword arguments.
    """
    def kwargs(spec):
        return {} if spec is True else dict(spec)

    stages: list = []
    if color_jitter:
        stages.append(PhotometricJitter(**kwargs(color_jitter)))
    if erase:
        stages.append(RandomErase(**kwargs(erase)))
    if scale:
        kw = kwargs(scale)
        if crop is not None:
            kw.setdefault("min_size", tuple(crop))
        stages.append(RandomScale(**kw))
    if crop is not None:
        stages.append(RandomCrop(tuple(crop)))
    if vertical_jitter:
        stages.append(VerticalJitter(**kwargs(vertical_jitter)))
    if camera:
        stages.append(CameraEffects(**kwargs(camera)))
    if denoise:
        stages.append(Denoise(**kwargs(denoise)))
    if upsample:
        stages.append(Upsample(**kwargs(upsample)))
    stages.append(ToTensor())
    if pad_multiple:
        stages.append(PadToMultiple(pad_multiple))
    return Compose(stages)
