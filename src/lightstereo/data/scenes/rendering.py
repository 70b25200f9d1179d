"""The synthetic scenes' rendering core: analytic shapes, layers and the exact two-view renderer.

A layer is a shape in left-image coordinates with a smooth disparity field and a texture; :func:`render`
orders layers by a z-buffer on disparity in both views and computes the occlusion mask exactly (see
:mod:`lightstereo.data.synthetic`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np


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
