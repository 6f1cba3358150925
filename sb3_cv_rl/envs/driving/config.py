"""Configuration of the driving world: the :class:`DrivingConfig` dataclass and the book's params.

Parameter names and units follow gym-carla's ``params`` dict, so the dict the book passes to
``gym.make('carla-v0', params=params)`` works here unchanged (:data:`BOOK_PARAMS`).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from sb3_cv_rl.keys import reject_unknown_keys

#: The sensors an observation Dict can hold, in the order they appear in it.
SENSOR_NAMES = ("camera", "lidar", "birdeye", "lidar_scan", "state", "route")

#: The maps ``town=`` accepts, and the CARLA names that mean one of them.
TOWNS = ("grid", "loop", "random")
TOWN_ALIASES = {"Town03": "grid"}

#: ``task_mode`` values: spawn anywhere with a random route, or always at the same place.
TASK_MODES = ("random", "fixed")

#: gym-carla keys that mean nothing in a 2D world; accepted with one warning naming them.
CARLA_ONLY_KEYS = frozenset(
    {"port", "ego_vehicle_filter", "pixor", "pixor_size", "max_ego_spawn_times"}
)

#: gym-carla's reward: the weight of each term of ``info["rewards"]``, and the constant added every step.
REWARD_WEIGHTS: dict[str, float] = {
    "r_collision": 200.0, "lspeed_lon": 1.0, "r_fast": 10.0, "r_out": 1.0, "r_steer": 5.0, "r_lat": 0.2,
    "constant": -0.1,
}

#: The book's ``params`` dict for gym-carla, verbatim (CARLA-only keys included).
BOOK_PARAMS: dict[str, Any] = {
    "number_of_vehicles": 10,
    "number_of_walkers": 0,
    "display_size": 256,  # screen size of bird-eye render
    "max_past_step": 1,  # the number of past steps to draw
    "dt": 0.1,  # time interval between two frames
    "discrete": True,  # whether to use discrete control space
    "discrete_acc": [-1.0, 0.0, 1.0],  # discrete value of accelerations
    "discrete_steer": [-0.3, 0.0, 0.3],  # discrete value of steering angles
    "continuous_accel_range": [-3.0, 3.0],  # continuous acceleration range
    "continuous_steer_range": [-0.3, 0.3],  # continuous steering angle range
    "ego_vehicle_filter": "vehicle.lincoln*",  # filter for defining ego vehicle
    "port": 2000,  # connection port
    "town": "Town03",  # which town to simulate
    "task_mode": "random",  # mode of the task, [random, roundabout (only for Town03)]
    "max_time_episode": 1000,  # maximum timesteps per episode
    "max_waypt": 12,  # maximum number of waypoints
    "obs_range": 32,  # observation range (meter)
    "lidar_bin": 0.125,  # bin size of lidar sensor (meter)
    "d_behind": 12,  # distance behind the ego vehicle (meter)
    "out_lane_thres": 2.0,  # threshold for out of lane
    "desired_speed": 8,  # desired speed (m/s)
    "max_ego_spawn_times": 200,  # maximum times to spawn ego vehicle
    "display_route": True,  # whether to render the desired route
    "pixor_size": 64,  # size of the pixor labels
    "pixor": False,  # whether to output PIXOR observation
}

#: The book's settings that mean something in 2D: what ``DrivingBook-v0`` is made with.
BOOK_SETTINGS: dict[str, Any] = {
    key: value for key, value in BOOK_PARAMS.items() if key not in CARLA_ONLY_KEYS
}


@dataclass
class DrivingConfig:
    """Every setting of the driving world, with gym-carla's names and units.

    :param observations: sensor keys of the observation Dict, any of
        ``camera``, ``lidar``, ``birdeye``, ``lidar_scan``, ``state``, ``route``.
    :param obs_size: side in pixels of every image observation. ``None``: ``obs_range / lidar_bin``
        when ``lidar_bin`` is given (gym-carla's rule), else 64.
    :param lidar_bin: metres per pixel of the LIDAR and bird-eye images. ``None``:
        ``obs_range / obs_size``. If both are given they must agree.
    """

    # --- gym-carla's params ---
    number_of_vehicles: int = 10  # traffic cars
    number_of_walkers: int = 0  # pedestrians crossing at crossings
    display_size: int = 256  # [px] side of each view in the render panel
    max_past_step: int = 1  # past steps of vehicle boxes drawn in the bird-eye view
    dt: float = 0.1  # [s] time per step
    discrete: bool = True  # Discrete(len(acc) * len(steer)) actions, else Box(-1, 1, (2,))
    discrete_acc: tuple[float, ...] = (-1.0, 0.0, 1.0)  # [m/s^2] accelerations (the book's)
    discrete_steer: tuple[float, ...] = (-0.3, 0.0, 0.3)  # [-1..1] steering commands
    continuous_accel_range: tuple[float, float] = (-3.0, 3.0)  # [m/s^2]
    continuous_steer_range: tuple[float, float] = (-0.3, 0.3)  # [-1..1] steering command
    town: str = "grid"  # grid (= "Town03"), loop or random
    task_mode: str = "random"  # random: random spawn and route; fixed: same start every episode
    max_time_episode: int = 1000  # [steps] truncation
    max_waypt: int = 12  # route waypoints tracked ahead of the car
    obs_range: float = 32.0  # [m] side of the LIDAR / bird-eye square
    # (obs_size and lidar_bin: None until __post_init__ derives one from the other)
    lidar_bin: float = None  # type: ignore[assignment]  # [m/px] resolution of the LIDAR / bird-eye images
    d_behind: float = 12.0  # [m] of the square behind the car
    out_lane_thres: float = 2.0  # [m] |lateral_distance| beyond which the episode ends
    desired_speed: float = 8.0  # [m/s] speed above which r_fast = -1
    display_route: bool = True  # draw the route in the bird-eye view and the LIDAR image
    # --- ours ---
    observations: tuple[str, ...] = ("camera", "lidar", "state")
    frame_stack: int = 1  # the last N frames of every key, stacked along its channel axis, oldest first
    obs_size: int = None  # type: ignore[assignment]  # [px] side of every image observation (default 64)
    route_length: float = 600.0  # [m] of the ego's route; reaching its end ends the episode
    waypoint_spacing: float = 4.0  # [m] between route waypoints
    max_speed: float = 30.0  # [m/s] the ego's speed limit (no reverse)
    max_steer_angle: float = 1.22  # [rad] wheel angle at steering command 1 (70 deg, as CARLA's)
    physics_substeps: int = 2  # pymunk steps (and bicycle-model integration steps) per step
    action_repeat: int = 1  # steps of dt each action is held for, rewards summed; one observation after the last
    traffic_speed: float = 8.0  # [m/s] mean desired speed of traffic cars
    camera_fov: float = 110.0  # [deg] horizontal field of view of the dashcam
    lidar_rays: int = 360  # rays of the LIDAR image
    lidar_scan_beams: int = 240  # beams of the lidar_scan vector (MetaDrive's default)
    lidar_scan_range: float = 50.0  # [m] range of the lidar_scan beams
    lidar_backend: str = "numpy"  # numpy (vectorised intersection) or pymunk (segment_query_first)
    reward_weights: dict[str, float] = None  # type: ignore[assignment]  # reward term weights by name (see Reward)

    def __post_init__(self) -> None:
        self.discrete_acc = tuple(float(v) for v in _sequence(self, "discrete_acc"))
        self.discrete_steer = tuple(float(v) for v in _sequence(self, "discrete_steer"))
        self.continuous_accel_range = _range(self, "continuous_accel_range")
        self.continuous_steer_range = _range(self, "continuous_steer_range")
        self.observations = tuple(_sequence(self, "observations"))
        self.town = TOWN_ALIASES.get(self.town, self.town)
        self.reward_weights = _reward_weights(self)
        self._resolve_resolution()
        self._validate()

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_params(
        cls, params: Mapping[str, Any] | None = None, **overrides: Any
    ) -> DrivingConfig:
        """Build a config from a gym-carla ``params`` dict and/or keyword arguments.

        Keyword arguments override ``params``. CARLA-only keys (``port``, ``pixor``, ...) are
        dropped with one warning naming them; any other unknown key is a ``ValueError`` that
        lists the valid ones.

        :param params: a gym-carla style dict, e.g. :data:`BOOK_PARAMS`.
        :param overrides: settings by name, e.g. ``number_of_vehicles=20``.
        """
        merged: dict[str, Any] = dict(params or {})
        # obs_size and lidar_bin say the same thing: one given as a keyword replaces the other's
        # value from ``params`` (the book's params with obs_size=64 means lidar_bin 0.5)
        for given, implied in (("obs_size", "lidar_bin"), ("lidar_bin", "obs_size")):
            if given in overrides and implied not in overrides:
                merged.pop(implied, None)
        merged.update(overrides)
        valid = [f.name for f in dataclasses.fields(cls)]
        reject_unknown_keys(merged, valid, "driving setting", also_accepted=CARLA_ONLY_KEYS)
        ignored = sorted(k for k in merged if k in CARLA_ONLY_KEYS)
        if ignored:
            warnings.warn(
                f"driving world: ignoring CARLA-only setting(s) {ignored}: they mean nothing in 2D",
                UserWarning,
                stacklevel=3,
            )
        return cls(**{k: v for k, v in merged.items() if k in valid})

    # ------------------------------------------------------------------ derived values
    @property
    def n_actions(self) -> int:
        """Number of discrete actions, ``len(discrete_acc) * len(discrete_steer)``."""
        return len(self.discrete_acc) * len(self.discrete_steer)

    @property
    def metres_per_pixel(self) -> float:
        """Resolution of the LIDAR and bird-eye images (and of the map raster)."""
        return self.lidar_bin

    # ------------------------------------------------------------------ checks
    def _resolve_resolution(self) -> None:
        if self.obs_size is None and self.lidar_bin is None:
            self.obs_size = 64
        if self.obs_size is None:
            _check(self, "lidar_bin", _positive(self.lidar_bin), "a number > 0")
            self.obs_size = int(round(self.obs_range / self.lidar_bin))
        _check(self, "obs_size", isinstance(self.obs_size, int) and not isinstance(self.obs_size, bool)
               and 36 <= self.obs_size <= 1024, "an int in [36, 1024]")
        if self.lidar_bin is None:
            self.lidar_bin = self.obs_range / self.obs_size
        _check(self, "lidar_bin", _positive(self.lidar_bin), "a number > 0")
        if abs(self.lidar_bin * self.obs_size - self.obs_range) > 1e-6 * self.obs_range:
            raise ValueError(
                f"lidar_bin={self.lidar_bin} and obs_size={self.obs_size} disagree with "
                f"obs_range={self.obs_range}: need obs_size * lidar_bin == obs_range; "
                "give only one of obs_size and lidar_bin"
            )

    def _validate(self) -> None:
        def integer(value: Any, low: int, high: int) -> bool:
            return isinstance(value, int) and not isinstance(value, bool) and low <= value <= high

        _check(self, "number_of_vehicles", integer(self.number_of_vehicles, 0, 60), "an int in [0, 60]")
        _check(self, "number_of_walkers", integer(self.number_of_walkers, 0, 40), "an int in [0, 40]")
        _check(self, "display_size", integer(self.display_size, 16, 2048), "an int in [16, 2048]")
        _check(self, "max_past_step", integer(self.max_past_step, 1, 10), "an int in [1, 10]")
        _check(self, "dt", _positive(self.dt) and self.dt <= 1.0, "a number in (0, 1] seconds")
        _check(self, "discrete", isinstance(self.discrete, bool), "True or False")
        _check(self, "discrete_acc", len(self.discrete_acc) > 0 and all(
            abs(a) <= 10 for a in self.discrete_acc), "a non-empty list of numbers in [-10, 10]")
        _check(self, "discrete_steer", len(self.discrete_steer) > 0 and all(
            abs(s) <= 1 for s in self.discrete_steer), "a non-empty list of numbers in [-1, 1]")
        low, high = self.continuous_accel_range
        _check(self, "continuous_accel_range", -10 <= low < high <= 10, "[low, high] with -10 <= low < high <= 10")
        low, high = self.continuous_steer_range
        _check(self, "continuous_steer_range", -1 <= low < high <= 1, "[low, high] with -1 <= low < high <= 1")
        _check(self, "town", self.town in TOWNS, f"one of {list(TOWNS) + list(TOWN_ALIASES)}")
        _check(self, "task_mode", self.task_mode in TASK_MODES, f"one of {list(TASK_MODES)}")
        _check(self, "max_time_episode", integer(self.max_time_episode, 1, 10**7), "an int >= 1")
        _check(self, "max_waypt", integer(self.max_waypt, 1, 100), "an int in [1, 100]")
        _check(self, "obs_range", _positive(self.obs_range) and self.obs_range <= 200, "a number in (0, 200] metres")
        _check(self, "d_behind", _number(self.d_behind) and 0 <= self.d_behind < self.obs_range,
               "a number in [0, obs_range) metres")
        _check(self, "out_lane_thres", _positive(self.out_lane_thres) and self.out_lane_thres <= 10,
               "a number in (0, 10] metres")
        _check(self, "desired_speed", _positive(self.desired_speed) and self.desired_speed <= 30,
               "a number in (0, 30] m/s")
        _check(self, "display_route", isinstance(self.display_route, bool), "True or False")
        _check(self, "observations", len(self.observations) > 0 and len(set(self.observations)) == len(
            self.observations) and all(o in SENSOR_NAMES for o in self.observations),
            f"a non-empty list of distinct names from {list(SENSOR_NAMES)}")
        _check(self, "frame_stack", integer(self.frame_stack, 1, 16), "an int in [1, 16]")
        _check(self, "route_length", _positive(self.route_length) and self.route_length <= 1e5,
               "a number in (0, 100000] metres")
        _check(self, "waypoint_spacing", _positive(self.waypoint_spacing) and self.waypoint_spacing <= 50,
               "a number in (0, 50] metres")
        _check(self, "max_speed", _positive(self.max_speed) and self.max_speed <= 30, "a number in (0, 30] m/s")
        _check(self, "max_steer_angle", _positive(self.max_steer_angle) and self.max_steer_angle < math.pi / 2,
               "a number in (0, pi/2) radians")
        _check(self, "physics_substeps", integer(self.physics_substeps, 1, 20), "an int in [1, 20]")
        _check(self, "action_repeat", integer(self.action_repeat, 1, 20), "an int in [1, 20]")
        _check(self, "traffic_speed", _positive(self.traffic_speed) and self.traffic_speed <= 20,
               "a number in (0, 20] m/s")
        _check(self, "camera_fov", _positive(self.camera_fov) and self.camera_fov < 170, "a number in (0, 170) degrees")
        _check(self, "lidar_rays", integer(self.lidar_rays, 8, 4096), "an int in [8, 4096]")
        _check(self, "lidar_scan_beams", integer(self.lidar_scan_beams, 1, 4096), "an int in [1, 4096]")
        _check(self, "lidar_scan_range", _positive(self.lidar_scan_range) and self.lidar_scan_range <= 200,
               "a number in (0, 200] metres")
        _check(self, "lidar_backend", self.lidar_backend in ("numpy", "pymunk"), "'numpy' or 'pymunk'")


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _positive(value: Any) -> bool:
    return _number(value) and value > 0


def _check(config: DrivingConfig, name: str, ok: bool, expected: str) -> None:
    if not ok:
        raise ValueError(f"bad driving setting {name}={getattr(config, name)!r}: expected {expected}")


def _sequence(config: DrivingConfig, name: str) -> tuple:
    value = getattr(config, name)
    if isinstance(value, str) or not hasattr(value, "__iter__"):
        raise ValueError(f"bad driving setting {name}={value!r}: expected a list")
    items = tuple(value)
    if name != "observations" and not all(_number(v) for v in items):
        raise ValueError(f"bad driving setting {name}={value!r}: expected a list of numbers")
    return items


def _reward_weights(config: DrivingConfig) -> dict[str, float]:
    given = config.reward_weights if config.reward_weights is not None else {}
    _check(config, "reward_weights", isinstance(given, Mapping), "a dict of term: weight")
    reject_unknown_keys(given, REWARD_WEIGHTS, "reward_weights term")
    for term, weight in given.items():
        if not _number(weight):
            raise ValueError(f"bad driving setting reward_weights[{term!r}]={weight!r}: expected a finite number")
    return {term: float(given.get(term, default)) for term, default in REWARD_WEIGHTS.items()}


def _range(config: DrivingConfig, name: str) -> tuple[float, float]:
    items = _sequence(config, name)
    if len(items) != 2:
        raise ValueError(f"bad driving setting {name}={getattr(config, name)!r}: expected [low, high]")
    return float(items[0]), float(items[1])


__all__ = [
    "BOOK_PARAMS",
    "BOOK_SETTINGS",
    "CARLA_ONLY_KEYS",
    "DrivingConfig",
    "REWARD_WEIGHTS",
    "SENSOR_NAMES",
    "TASK_MODES",
    "TOWNS",
]
