"""Pinhole cameras with OpenCV's lens distortion (k1, k2, p1, p2, k3): the lens intrinsics a
``camera.json`` holds (what ``track --calibrate-camera`` measures), and the set-ups the synthetic
camera films with (intrinsics, where the camera hangs, how it renders).

Frames: the arena's (x right, y up, z up, metres); OpenCV's camera frame (x right, y down, z along
the optical axis)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..files import Fields, load_json, write_atomic


@dataclass(frozen=True)
class Lens:
    width: int
    height: int
    K: np.ndarray                       # 3x3 camera matrix
    dist: np.ndarray                    # (5,) k1, k2, p1, p2, k3
    rms_px: float | None = None         # calibration's reprojection error, if measured

    def undistort(self, px: np.ndarray) -> np.ndarray:
        """(N, 2) pixels -> ideal (distortion-free) pixels of the same camera matrix."""
        import cv2
        pts = np.asarray(px, np.float64).reshape(-1, 1, 2)
        if not np.any(self.dist):
            return pts.reshape(-1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-10)
        if hasattr(cv2, "undistortPointsIter"):   # OpenCV 4; 5 takes the criteria directly
            return cv2.undistortPointsIter(pts, self.K, self.dist, None, self.K, crit).reshape(-1, 2)
        return cv2.undistortPoints(pts, self.K, self.dist, P=self.K, criteria=crit).reshape(-1, 2)

    def to_json(self) -> dict:
        return {"width": self.width, "height": self.height, "camera_matrix": self.K.tolist(),
                "distortion": self.dist.tolist(), "rms_px": self.rms_px}

    def save(self, path: str | Path) -> None:
        write_atomic(path, json.dumps(self.to_json(), indent=1) + "\n")


def load_lens(path: str | Path) -> Lens:
    f = Fields(load_json(path), path)
    K = np.array(f.data.get("camera_matrix"), dtype=object)
    if K.shape != (3, 3) or not all(isinstance(v, (int, float)) for v in K.ravel()):
        raise f.error("camera_matrix", "expected a 3x3 matrix of numbers")
    K = K.astype(float)
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise f.error("camera_matrix", "focal lengths must be positive")
    dist = f.numbers("distortion")
    if len(dist) not in (4, 5, 8):
        raise f.error("distortion", f"expected 4, 5 or 8 coefficients, got {len(dist)}")
    return Lens(f.integer("width", lo=16, hi=10000), f.integer("height", lo=16, hi=10000), K,
                np.array(dist), f.data.get("rms_px"))


@dataclass(frozen=True)
class Nudge:
    """The camera is bumped ``at_s`` into the video: it shifts and turns a little."""
    at_s: float
    dx_m: float = 0.0
    dy_m: float = 0.0
    yaw_deg: float = 0.0


@dataclass(frozen=True)
class Rig:
    """A synthetic camera set-up. The camera hangs ``height_m`` above the floor and looks at
    ``target``, tilted ``tilt_deg`` from straight down towards ``azimuth_deg`` (the direction
    from the camera's foot to the target); the focal length fits ``fit_m`` (a square around the
    target) into the frame unless given."""

    name: str
    width: int = 640
    height: int = 480
    fps: float = 25.0
    height_m: float = 1.5
    tilt_deg: float = 0.0
    azimuth_deg: float = 90.0
    roll_deg: float = 0.0
    target: tuple[float, float] = (0.5, 0.5)
    fit_m: float = 1.08
    focal_px: float | None = None
    distortion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)
    exposure_s: float = 0.02            # motion blur: the shutter stays open this long
    noise: float = 3.0                  # sensor noise, grey levels (sigma)
    vignetting: float = 0.35            # brightness lost in the corners
    light_gradient: float = 0.25        # uneven room light across the arena, fraction
    blur_px: float = 0.6                # optics (Gaussian sigma)
    nudge: Nudge | None = None

    def focal(self) -> float:
        if self.focal_px:
            return float(self.focal_px)
        R, C = self.pose(0.0)
        h = self.fit_m / 2
        tx, ty = self.target
        pts = np.array([[tx + sx * h, ty + sy * h, 0.0] for sx in (-1, 1) for sy in (-1, 1)]
                       + [[tx + sx * h, ty, 0.0] for sx in (-1, 1)]
                       + [[tx, ty + sy * h, 0.0] for sy in (-1, 1)])
        cam = (pts - C) @ R          # world -> camera (R's columns are the camera axes)
        xn, yn = np.abs(cam[:, 0] / cam[:, 2]), np.abs(cam[:, 1] / cam[:, 2])
        return float(min((self.width / 2) / xn.max(), (self.height / 2) / yn.max()))

    def lens(self) -> Lens:
        f = self.focal()
        K = np.array([[f, 0, (self.width - 1) / 2], [0, f, (self.height - 1) / 2], [0, 0, 1]])
        return Lens(self.width, self.height, K, np.array(self.distortion, float))

    def pose(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(R, C): R's columns are the camera's x, y, z axes in the arena frame; C its centre."""
        az = math.radians(self.azimuth_deg)
        back = self.height_m * math.tan(math.radians(self.tilt_deg))
        tx, ty = self.target
        C = np.array([tx - back * math.cos(az), ty - back * math.sin(az), self.height_m])
        yaw = 0.0
        if self.nudge and t_s >= self.nudge.at_s:
            C = C + [self.nudge.dx_m, self.nudge.dy_m, 0.0]
            yaw = math.radians(self.nudge.yaw_deg)
        z = np.array([tx, ty, 0.0]) - C
        z /= np.linalg.norm(z)
        x = np.array([math.sin(az), -math.cos(az), 0.0])   # the image's right, horizontal
        y = np.cross(z, x)
        roll = math.radians(self.roll_deg) + yaw
        c, s = math.cos(roll), math.sin(roll)
        x, y = c * x + s * y, -s * x + c * y
        return np.stack([x, y, z], axis=1), C


RIGS = {
    # a webcam straight above the arena, a mildly barrel-distorting lens
    "overhead": Rig("overhead", 640, 480, 25.0, 1.5, 0.0, distortion=(-0.08, 0.02, 0, 0, 0)),
    # an HD camera 2 m up, tilted 12 degrees, bumped 4 s into the video
    "hd": Rig("hd", 1280, 720, 30.0, 2.0, 12.0, azimuth_deg=75.0,
              nudge=Nudge(4.0, 0.006, -0.004, 0.4)),
    # a wide-angle camera low and steep from the side: 25 degrees of tilt, strong distortion
    "tilted": Rig("tilted", 960, 720, 30.0, 1.2, 25.0, distortion=(-0.28, 0.08, 0.0008,
                                                                   -0.0005, 0), fit_m=1.12),
}


def load_rig(spec: str | None) -> Rig:
    """A built-in set-up by name, or a JSON file of Rig fields (``base`` names one to start from)."""
    if spec is None:
        return RIGS["overhead"]
    if spec in RIGS:
        return RIGS[spec]
    if not Path(spec).suffix:
        raise InputError("--camera", f"{spec!r} is neither a set-up ({', '.join(RIGS)}) nor a "
                         "JSON file")
    f = Fields(load_json(spec), spec)
    base = RIGS[f.string("base", "overhead", choices=tuple(RIGS))]
    allowed = {k for k in base.__dataclass_fields__ if k != "name"} | {"base"}
    f.reject_unknown(allowed)
    kw: dict = {}
    for key in ("width", "height"):
        if key in f.data:
            kw[key] = f.integer(key, lo=160, hi=1920)
    ranges = {"fps": (5, 120), "height_m": (0.3, 5), "tilt_deg": (0, 60),
              "azimuth_deg": (-360, 360), "roll_deg": (-360, 360), "fit_m": (0.1, 10),
              "focal_px": (10, 20000), "exposure_s": (0, 0.2), "noise": (0, 50),
              "vignetting": (0, 0.9), "light_gradient": (0, 0.9), "blur_px": (0, 5)}
    for key, (lo, hi) in ranges.items():
        if key in f.data:
            kw[key] = f.number(key, lo=lo, hi=hi)
    if "target" in f.data:
        kw["target"] = tuple(f.numbers("target", 2))
    if "distortion" in f.data:
        kw["distortion"] = tuple(f.numbers("distortion", 5))
    if "nudge" in f.data:
        n = f.table("nudge")
        n.reject_unknown({"at_s", "dx_m", "dy_m", "yaw_deg"})
        kw["nudge"] = Nudge(n.number("at_s", lo=0), n.number("dx_m", 0.0, lo=-0.5, hi=0.5),
                            n.number("dy_m", 0.0, lo=-0.5, hi=0.5),
                            n.number("yaw_deg", 0.0, lo=-30, hi=30))
    return replace(base, name=Path(spec).stem, **kw)


def pixel_rays(lens: Lens) -> np.ndarray:
    """(H, W, 3) direction of every pixel's ray in the camera frame (z = 1)."""
    u, v = np.meshgrid(np.arange(lens.width, dtype=np.float64),
                       np.arange(lens.height, dtype=np.float64))
    ideal = lens.undistort(np.stack([u.ravel(), v.ravel()], axis=1))
    f, c = np.diag(lens.K)[:2], lens.K[:2, 2]
    xy = (ideal - c) / f
    return np.concatenate([xy, np.ones((len(xy), 1))], axis=1).reshape(lens.height, lens.width, 3)


__all__ = ["Lens", "Rig", "RIGS", "Nudge", "load_lens", "load_rig", "pixel_rays"]
