"""The Khepera: its constants, read from ``hardware/khepera.toml`` (the one source of truth), and
the robot contract every body implements (the simulated robot, the serial robot on the real Khepera
or on the fake one). ``khepera_s2r.check.check_robot`` runs the contract against any of them."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from .files import Fields, load_toml
from .paths import HARDWARE, data_file


@dataclass(frozen=True)
class Frame:
    """One sensor reading. ``proximity`` and ``light`` are int arrays of 8; ``t_ns`` is the time
    the frame was taken (simulated or wall-clock, as the robot keeps it)."""

    t_ns: int
    proximity: np.ndarray
    light: np.ndarray


@dataclass(frozen=True)
class Truth:
    """Where the robot really is and what happened to it, as something outside its own sensors
    knows it (the simulator, the fake robot's overhead tracker, a camera). Counts run from the
    start of the robot's life; ``None`` where the source cannot tell."""

    x_m: float
    y_m: float
    heading_deg: float
    collisions: int | None = None   # onsets of contact with a solid
    hits: int | None = None         # lamp hits (see ``khepera_s2r.tasks.LampTask``)

    @property
    def pose(self) -> tuple[float, float, float]:
        return self.x_m, self.y_m, self.heading_deg


class Robot:
    """The contract between a controller and a body, as Gymnasium's ``Env`` is for agents. One
    control step is ``read()``, ``drive()``, then ``wait()`` for the rest of the period.

    - ``read() -> Frame``: the eight proximity values (ints 0..1023, higher is closer) and eight
      ambient light values (ints 0..525, lower is brighter), and the robot clock's ``t_ns``.
    - ``drive(left, right)``: wheel speeds in robot units (1 unit = 8 mm/s), held until the next
      call; ints within the profile's ``speed_max_units``.
    - ``wait(seconds)``: let time pass with the command held: the simulator advances, hardware
      sleeps. ``seconds >= 0``; a negative value is a ``ValueError``.
    - ``close()``: stop the wheels and release the body; safe to call twice. A robot is a context
      manager that closes on exit.
    - ``truth() -> Truth | None``: the true pose and counts, where something knows them.
    - ``travel() -> (left_m, right_m) | None``: cumulative wheel travel from the encoders, for
      odometry, where the body has encoders.

    Failures of the body's link raise ``khepera_s2r.errors.LinkError``; the episode loop decides
    whether a step is lost or the run is over."""

    def read(self) -> Frame:
        raise NotImplementedError

    def drive(self, left: int, right: int) -> None:
        raise NotImplementedError

    def wait(self, seconds: float) -> None:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def truth(self) -> Truth | None:
        return None

    def travel(self) -> tuple[float, float] | None:
        return None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass(frozen=True)
class Profile:
    diameter_m: float
    height_m: float
    wheel_base_m: float
    wheel_radius_m: float
    wheel_width_m: float
    mass_kg: float
    speed_unit_m_s: float
    pulse_m: float
    speed_max_units: int
    command_max_units: int
    sensor_names: tuple[str, ...]
    sensor_xy_m: np.ndarray          # (8, 2) in the robot frame
    sensor_heading_rad: np.ndarray   # (8,)
    prox_max: int
    prox_refresh_s: float
    prox_height_m: float
    prox_curve_m: np.ndarray
    prox_curve_value: np.ndarray
    prox_ray_half_angle_rad: float
    prox_ray_weights: np.ndarray
    prox_noise: float
    light_max: int
    light_dark: float
    light_bright: float
    light_half_distance_m: float
    light_core_radius_m: float
    light_cone_half_angle_rad: float
    light_noise: float
    translation_noise: float
    rotation_noise: float
    baud: int
    bytesize: int
    parity: str
    stopbits: int
    link_timeout_s: float
    link_retries: int

    @property
    def radius_m(self) -> float:
        return self.diameter_m / 2

    @property
    def prox_range_m(self) -> float:
        return float(self.prox_curve_m[-1])


def load_profile(path: str | Path) -> Profile:
    f = Fields(load_toml(path), path)
    body, units, prox, light, motors, link = (
        f.table(k) for k in ("body", "units", "proximity", "light", "motors", "link"))
    sensors = f.tables("sensor")
    if len(sensors) != 8:
        raise f.error("sensor", f"expected 8 sensors, got {len(sensors)}")
    curve_mm, curve_v = prox.numbers("curve_mm"), prox.numbers("curve_value")
    if len(curve_mm) != len(curve_v) or len(curve_mm) < 2 or np.any(np.diff(curve_mm) <= 0):
        raise prox.error("curve_mm", "needs increasing distances, one value each")
    weights = prox.numbers("ray_weights")
    return Profile(
        diameter_m=body.number("diameter_m", lo=0.01, hi=0.2),
        height_m=body.number("height_m", lo=0.005, hi=0.2),
        wheel_base_m=body.number("wheel_base_m", lo=0.01, hi=0.2),
        wheel_radius_m=body.number("wheel_radius_m", lo=0.001, hi=0.1),
        wheel_width_m=body.number("wheel_width_m", lo=0.001, hi=0.05),
        mass_kg=body.number("mass_kg", lo=0.001, hi=10),
        speed_unit_m_s=units.number("speed_unit_m_s", lo=1e-5, hi=1),
        pulse_m=units.number("pulse_m", lo=1e-7, hi=1e-2),
        speed_max_units=units.integer("speed_max_units", lo=1, hi=1000),
        command_max_units=units.integer("command_max_units", lo=1, hi=1000),
        sensor_names=tuple(s.string("name") for s in sensors),
        sensor_xy_m=np.array([[s.number("x_m"), s.number("y_m")] for s in sensors]),
        sensor_heading_rad=np.radians([s.number("heading_deg", lo=-360, hi=360) for s in sensors]),
        prox_max=prox.integer("max_value", lo=1),
        prox_refresh_s=prox.number("refresh_s", lo=0.001, hi=1),
        prox_height_m=prox.number("height_m", lo=0.001, hi=0.2),
        prox_curve_m=np.array(curve_mm) / 1000.0,
        prox_curve_value=np.array(curve_v),
        prox_ray_half_angle_rad=math.radians(prox.number("ray_half_angle_deg", lo=0, hi=89)),
        prox_ray_weights=np.array(weights) / sum(weights),
        prox_noise=prox.number("noise", lo=0, hi=0.9),
        light_max=light.integer("max_value", lo=1),
        light_dark=light.number("dark_value", lo=0),
        light_bright=light.number("bright_value", lo=0),
        light_half_distance_m=light.number("half_distance_m", lo=1e-3),
        light_core_radius_m=light.number("core_radius_m", lo=1e-4),
        light_cone_half_angle_rad=math.radians(light.number("cone_half_angle_deg", lo=1, hi=180)),
        light_noise=light.number("noise", lo=0, hi=0.9),
        translation_noise=motors.number("translation_noise", lo=0, hi=0.9),
        rotation_noise=motors.number("rotation_noise", lo=0, hi=0.9),
        baud=link.integer("baud", lo=300),
        bytesize=link.integer("bytesize", lo=5, hi=8),
        parity=link.string("parity", choices=("N", "E", "O")),
        stopbits=link.integer("stopbits", lo=1, hi=2),
        link_timeout_s=link.number("timeout_s", lo=0.001, hi=60),
        link_retries=link.integer("retries", lo=0, hi=100),
    )


@lru_cache(maxsize=None)
def profile() -> Profile:
    """The default Khepera profile (hardware/khepera.toml)."""
    return load_profile(data_file(HARDWARE, "khepera.toml"))
