"""Occlusion-aware views of a plant scene from one camera pose (the tomato cameras' "renderer").

Each fruit in front of the camera (centre depth > 3 cm) is sampled on its silhouette disc (the
:func:`~harvest_servo.perception.tomato_detector.unit_disc` pattern scaled by the radius, in the plane through the
centre facing the camera). A sample is hidden, per occluder kind, when the ray to it meets first

* a leaf disc (nearer than the fruit centre),
* a pedicel capsule (any fruit's, radius ``scene.pedicel_radius_m``; the fruit's own pedicel counts from 5 % of
  the ray on, so its root at the calyx does not hide the fruit),
* the stem cylinder (from the ground to 1.6 m),
* another fruit nearer to the camera (ray-sphere test),

or when it projects outside the image. Returns :class:`~harvest_servo.perception.tomato_detector.FruitView` records
in scene order; the detector model is applied by the perception stages. Camera pose ``x_B = R x_C + t``; m, px.
"""

from __future__ import annotations

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.geometry.se3 import SE3
from harvest_servo.perception.tomato_detector import OCCLUDERS, FruitView, OccluderKind
from harvest_servo.worlds.tomato_scene import PlantScene

_ROW = {k: i for i, k in enumerate(OCCLUDERS)}


def _seg_dist(P: np.ndarray, A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance between the segments [0, P_j] (rows of P) and [A, B], and the parameter s_j on [0, P_j]."""
    d1 = P
    d2 = B - A
    r = -A
    a = np.einsum("ij,ij->i", d1, d1)
    e = float(d2 @ d2)
    f = float(d2 @ r)
    c = d1 @ r
    b = d1 @ d2
    denom = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > 1e-15, np.clip((b * f - c * e) / denom, 0.0, 1.0), 0.0)
        t = (b * s + f) / e
        lo = t < 0.0
        hi = t > 1.0
        s = np.where(lo, np.clip(-c / a, 0.0, 1.0), np.where(hi, np.clip((b - c) / a, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    diff = s[:, None] * d1 - (A + t[:, None] * d2)
    return np.sqrt(np.einsum("ij,ij->i", diff, diff)), s


def render_views(scene: PlantScene, cam: PinholeCamera, pose: SE3, disc: tuple[np.ndarray, np.ndarray]
                 ) -> tuple[FruitView, ...]:
    """The views of every fruit in front of the camera at ``pose`` (true pose), sampled on ``disc``."""
    Rt = pose.R.T
    to_cam = lambda x: Rt @ (np.asarray(x, float) - pose.t)  # noqa: E731
    du, dv = disc
    tom = scene.tomatoes
    centres = [to_cam(t.centre) for t in tom]
    peds = [(to_cam(t.calyx), to_cam(t.pedicel_tip), scene.pedicel_radius_m) for t in tom]
    st = scene.stem
    stem_seg = (to_cam(np.array([st.x, st.y, 0.0])), to_cam(np.array([st.x, st.y, 1.6])), st.radius)
    leaves = [(to_cam(lf.centre), lf.radius) for lf in scene.leaves]
    views = []
    for i, t in enumerate(tom):
        C = centres[i]
        if C[2] <= 0.03:
            continue
        P = np.stack([C[0] + t.radius * du, C[1] + t.radius * dv, np.full_like(du, C[2])], -1)
        hidden = np.zeros((len(OCCLUDERS), du.shape[0]), bool)
        uv, _ = cam.project(P)  # the camera model, distortion included
        hidden[_ROW[OccluderKind.IMAGE_BORDER]] = ~cam.in_image(uv)
        leaf = hidden[_ROW[OccluderKind.LEAF]]
        for Lc, Lr in leaves:
            if Lc[2] <= 0.0 or Lc[2] >= C[2]:
                continue
            hp = P[:, :2] * (Lc[2] / P[:, 2])[:, None]
            leaf |= np.hypot(hp[:, 0] - Lc[0], hp[:, 1] - Lc[1]) < Lr
        ped = hidden[_ROW[OccluderKind.PEDICEL]]
        for j, (A, B, rp) in enumerate(peds):
            if j != i and A[2] > C[2] + tom[j].radius + 0.06:
                continue
            d, s = _seg_dist(P, A, B)
            ped |= (d < rp) & (s < 0.999) & (s > 0.05)
        d, s = _seg_dist(P, stem_seg[0], stem_seg[1])
        hidden[_ROW[OccluderKind.STEM]] |= (d < stem_seg[2]) & (s < 0.999)
        fruit = hidden[_ROW[OccluderKind.FRUIT]]
        for j, Cj in enumerate(centres):
            if j == i or Cj[2] >= C[2] or Cj[2] <= 0:
                continue
            # ray-sphere: distance of the other centre to the ray through each sample
            dirs = P / np.linalg.norm(P, axis=1)[:, None]
            proj = dirs @ Cj
            perp = np.linalg.norm(Cj[None, :] - proj[:, None] * dirs, axis=1)
            fruit |= (perp < tom[j].radius) & (proj > 0)
        views.append(FruitView(t.id, t.ripe, t.confidence_clear, uv, hidden, 2 * cam.fx * t.radius / C[2],
                               float(C[2]), float(C[2]) - t.radius))
    return tuple(views)


__all__ = ["render_views"]
