"""The marker set-up (``hardware/tracking.toml``): the ArUco dictionary, the fixed markers on the
arena floor and the robot's marker, with each marker's corners in arena (or robot) coordinates.

Corner order is OpenCV's (top-left, top-right, bottom-right, bottom-left of the printed marker),
with the marker's "up" along +y and its "right" along +x."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..files import Fields, load_toml
from ..paths import HARDWARE, data_file

# Square dictionaries only: the marker's cell count follows from the name.
DICTIONARIES = ("DICT_4X4_50", "DICT_4X4_100", "DICT_4X4_250", "DICT_5X5_50", "DICT_5X5_100",
                "DICT_6X6_50", "DICT_6X6_100", "DICT_ARUCO_ORIGINAL")


@dataclass(frozen=True)
class Marker:
    id: int
    x_m: float
    y_m: float
    size_m: float
    angle_deg: float = 0.0   # the marker's x axis, counter-clockwise from the frame's x axis

    def corners(self) -> np.ndarray:
        """(4, 2) corners in the marker's frame (arena for anchors, robot for the robot)."""
        h = self.size_m / 2
        local = np.array([[-h, h], [h, h], [h, -h], [-h, -h]])
        a = math.radians(self.angle_deg)
        rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        return local @ rot.T + [self.x_m, self.y_m]


@dataclass(frozen=True)
class RobotMarker:
    marker: Marker       # its pose in the robot frame (offsets)
    height_m: float


@dataclass(frozen=True)
class TrackingSetup:
    dictionary: str
    anchors: tuple[Marker, ...]
    robot: RobotMarker
    source: str = ""

    def aruco_dictionary(self):
        import cv2
        return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))

    def anchor_corners(self) -> dict[int, np.ndarray]:
        return {a.id: a.corners() for a in self.anchors}


def default_path() -> Path:
    return data_file(HARDWARE, "tracking.toml")


def load_tracking(path: str | Path | None = None) -> TrackingSetup:
    path = Path(path) if path else default_path()
    f = Fields(load_toml(path), path)
    f.reject_unknown({"dictionary", "anchor", "robot"})
    dictionary = f.string("dictionary", choices=DICTIONARIES)
    import cv2
    capacity = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary)).bytesList.shape[0]
    anchors, seen = [], {}
    for a in f.tables("anchor"):
        a.reject_unknown({"id", "x_m", "y_m", "size_m", "angle_deg"})
        m = Marker(a.integer("id", lo=0, hi=capacity - 1), a.number("x_m", lo=-10, hi=10),
                   a.number("y_m", lo=-10, hi=10), a.number("size_m", lo=0.005, hi=1.0),
                   a.number("angle_deg", 0.0, lo=-360, hi=360))
        if m.id in seen:
            raise a.error("id", f"marker {m.id} is also {seen[m.id]}")
        seen[m.id] = a.prefix
        anchors.append(m)
    if len(anchors) < 4:
        raise f.error("anchor", f"needs at least 4 fixed markers, got {len(anchors)}")
    r = f.table("robot")
    r.reject_unknown({"id", "size_m", "height_m", "offset_x_m", "offset_y_m", "offset_deg"})
    rid = r.integer("id", lo=0, hi=capacity - 1)
    if rid in seen:
        raise r.error("id", f"marker {rid} is also {seen[rid]}")
    robot = RobotMarker(
        Marker(rid, r.number("offset_x_m", 0.0, lo=-0.2, hi=0.2),
               r.number("offset_y_m", 0.0, lo=-0.2, hi=0.2), r.number("size_m", lo=0.005, hi=0.5),
               r.number("offset_deg", 0.0, lo=-360, hi=360)),
        r.number("height_m", lo=0.0, hi=0.5))
    return TrackingSetup(dictionary, tuple(anchors), robot, str(path))


def marker_image(setup: TrackingSetup, marker_id: int, cell_px: int) -> np.ndarray:
    """The marker's black-and-white image (uint8), ``cell_px`` pixels per cell, no margin."""
    import cv2
    d = setup.aruco_dictionary()
    cells = d.markerSize + 2
    return cv2.aruco.generateImageMarker(d, marker_id, cells * cell_px)

