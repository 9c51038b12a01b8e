"""Dead reckoning: the pose a robot believes it has, from its wheel travel (the encoders)."""

from __future__ import annotations

import math

from ..robot import Profile, profile


class Odometry:
    """Dead reckoning from wheel travel (encoders): the pose a robot believes it has."""

    def __init__(self, pose=(0.0, 0.0, 0.0), profile_: Profile | None = None):
        self.p = profile_ or profile()
        self.x, self.y, self.th = pose[0], pose[1], math.radians(pose[2])
        self._last: tuple[float, float] | None = None

    def update(self, left_m: float, right_m: float) -> tuple[float, float, float]:
        """Feed cumulative wheel travel; returns x_m, y_m, heading_deg."""
        if self._last is not None:
            dl, dr = left_m - self._last[0], right_m - self._last[1]
            ds, dth = (dl + dr) / 2, (dr - dl) / self.p.wheel_base_m
            self.x += ds * math.cos(self.th + dth / 2)
            self.y += ds * math.sin(self.th + dth / 2)
            self.th += dth
        self._last = (left_m, right_m)
        return self.pose

    @property
    def pose(self) -> tuple[float, float, float]:
        h = math.degrees(math.atan2(math.sin(self.th), math.cos(self.th)))
        return self.x, self.y, h
