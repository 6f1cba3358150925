"""``sb3_cv_rl/Highway-v0``: highway-env's scenarios behind the driving world's observation Dict.

highway-env simulates the traffic and the ego (its own vehicles, rewards and ends); this adapter
reads the ego and the road after each step and builds the same keys as
:class:`sb3_cv_rl.envs.driving.env.DrivingEnv`, with the same meanings, dtypes and value ranges:

- ``camera``: highway-env's rendered top-down view around the ego, ``(obs_size, obs_size, 3)``
  uint8 RGB (``(obs_size, obs_size, 1)`` with ``grayscale=True``); as highway-env draws it, it
  is aligned with the world, not turned with the car (forward is right on the highway);
- ``lidar``: highway-env's ``LidarObservation`` beams drawn as a bird-eye image in the driving
  world's LIDAR format, ``(obs_size, obs_size, 3)`` uint8, forward up: channel 0 where the beams
  hit cars and obstacles, and the road's solid edge lines; channel 1 the lanes the beams reach;
  channel 2 the centre of the ego's lane ahead (its planned route where it has one);
- ``lidar_scan``: the beams' distances over ``lidar_scan_range``, ``(lidar_scan_beams,)`` float32
  in [0, 1]: beam 0 straight ahead, the others counter-clockwise (left first);
- ``state``: ``[lateral_distance, -delta_yaw, speed, vehicle_front]`` from the ego's lane,
  float32 clipped to ``[-out_lane_thres, -1, -5, 0] .. [out_lane_thres, 1, 30, 1]``:
  lateral distance [m] from the lane centre (positive to the right), heading error [rad]
  (``delta_yaw`` positive when the car points right of the lane), speed [m/s], and 1 when a car
  or obstacle is ahead in the lane within 15 m (centre to centre, along the lane).

``frame_stack=N`` stacks the last N frames of every key along its channel axis, oldest first,
as in the driving world.

highway-env's world has y pointing down the screen, so a heading that grows turns right; the
adapter converts to the driving world's frame (y up) where the two differ.

Example::

    env = gym.make("sb3_cv_rl/Highway-v0", scenario="merge-v0", config={"vehicles_count": 10},
                   observations=("lidar", "state"))
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import cv2
import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_cv_rl.envs.driving.geometry import wrap_angle
from sb3_cv_rl.envs.driving.rendering import SHIFT, EgoWindow, has_display, panel
from sb3_cv_rl.envs.driving.sensors import mark_hits, state_bounds
from sb3_cv_rl.envs.driving.simulation import VEHICLE_FRONT_DISTANCE
from sb3_cv_rl.envs.frame_stack import FrameStack
from sb3_cv_rl.keys import reject_unknown_keys

SENSOR_NAMES = ("camera", "lidar", "lidar_scan", "state")
ACTIONS = ("discrete", "continuous")
LANE_SAMPLE_SPACING = 1.0  # [m] between the points drawn along curved lanes
SOLID_LINES = (2, 3)  # highway-env's LineType.CONTINUOUS and CONTINUOUS_LINE


@dataclass
class HighwayConfig:
    """Settings of :class:`HighwayAdapterEnv`; ``config`` goes to highway-env as it is."""

    scenario: str = "highway-fast-v0"  # any highway-env id
    config: dict[str, Any] = field(default_factory=dict)  # highway-env's configuration
    observations: tuple[str, ...] = ("camera", "lidar", "state")  # keys of the observation Dict
    action: str = "discrete"  # "discrete": highway-env's meta-actions; "continuous": accel, steer
    obs_size: int = 64  # [px] side of the camera and LIDAR images
    obs_range: float = 64.0  # [m] side of the square the images show
    d_behind: float = 16.0  # [m] of that square behind the ego
    grayscale: bool = False  # camera as one grey channel instead of RGB
    lidar_scan_beams: int = 64  # beams (highway-env's LidarObservation cells)
    lidar_scan_range: float = 50.0  # [m] range of the beams
    out_lane_thres: float = 2.0  # [m] bound of the state's lateral_distance
    frame_stack: int = 1  # the last N frames of every key, stacked along its channel axis, oldest first

    def __post_init__(self) -> None:
        self.observations = tuple(self.observations)
        if not self.observations:
            raise ValueError(f"observations is empty; choose some of {', '.join(SENSOR_NAMES)}")
        reject_unknown_keys(self.observations, SENSOR_NAMES, "highway observation")
        if self.action not in ACTIONS:
            raise ValueError(f"action={self.action!r}: expected one of {', '.join(ACTIONS)}")
        if not isinstance(self.config, Mapping):
            raise ValueError(f"config must be a dict of highway-env settings, got {type(self.config).__name__}")
        self.config = dict(self.config)
        if "observation" in self.config:
            raise ValueError("config['observation'] is chosen by the adapter; pick the keys with "
                             f"observations= (any of {', '.join(SENSOR_NAMES)})")
        for name in ("obs_size", "lidar_scan_beams"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name}={getattr(self, name)!r} must be a positive integer")
        stack = self.frame_stack
        if not isinstance(stack, int) or isinstance(stack, bool) or not 1 <= stack <= 16:
            raise ValueError(f"frame_stack={self.frame_stack!r} must be an int in [1, 16]")
        if self.obs_size < 36 and ({"camera", "lidar"} & set(self.observations)):
            raise ValueError(f"obs_size={self.obs_size} is too small: SB3 treats images from 36 px up as images")
        for name in ("obs_range", "lidar_scan_range", "out_lane_thres"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"{name}={getattr(self, name)!r} must be positive")
        if not 0 <= self.d_behind < self.obs_range:
            raise ValueError(f"d_behind={self.d_behind!r} must lie in [0, obs_range={self.obs_range})")

    @property
    def metres_per_pixel(self) -> float:
        return self.obs_range / self.obs_size


def highway_ids() -> list[str]:
    """The highway-env ids that Gymnasium knows."""
    import highway_env

    gym.register_envs(highway_env)
    return sorted(env_id for env_id, spec in gym.registry.items()
                  if isinstance(spec.entry_point, str) and spec.entry_point.startswith("highway_env"))


class RoadDrawing:
    """The road of one episode as polylines in the driving world's frame (y up), drawn into the
    ego window: lane centres (with their widths) and the solid edge lines."""

    def __init__(self, road: Any) -> None:
        self.lanes: list[tuple[np.ndarray, float]] = []  # (points (K, 2), width [m])
        self.edges: list[np.ndarray] = []
        corners = []
        for lane in road.network.lanes_list():
            length = float(lane.length)
            straight = type(lane).__name__ == "StraightLane"
            count = 2 if straight else max(2, int(math.ceil(length / LANE_SAMPLE_SPACING)) + 1)
            s = np.linspace(0.0, length, count)
            width = float(lane.width_at(0.0))
            self.lanes.append((_flip(lane_points(lane, s, 0.0)), width))
            for side, line_type in enumerate(lane.line_types):
                if int(line_type) in SOLID_LINES:
                    self.edges.append(_flip(lane_points(lane, s, (side - 0.5) * width)))
            points = self.lanes[-1][0]
            corners.append((points.min(axis=0) - width, points.max(axis=0) + width))
        self._low = np.array([c[0] for c in corners]).reshape(-1, 2)
        self._high = np.array([c[1] for c in corners]).reshape(-1, 2)
        self._edge_low = np.array([e.min(axis=0) for e in self.edges]).reshape(-1, 2)
        self._edge_high = np.array([e.max(axis=0) for e in self.edges]).reshape(-1, 2)

    def draw(self, window: EgoWindow, reach: float, ground: np.ndarray, edges: np.ndarray) -> None:
        """Lanes within ``reach`` metres of the ego into ``ground``, solid lines into ``edges``."""
        centre = np.array([window.x, window.y])
        mpp = window.mpp
        for index in _near(self._low, self._high, centre, reach):
            points, width = self.lanes[index]
            thickness = max(1, int(round(width / mpp)))
            cv2.polylines(ground, [window.fixed(points)], False, 255, thickness, cv2.LINE_8, SHIFT)
        for index in _near(self._edge_low, self._edge_high, centre, reach):
            cv2.polylines(edges, [window.fixed(self.edges[index])], False, 255, 1, cv2.LINE_8, SHIFT)


def _near(low: np.ndarray, high: np.ndarray, centre: np.ndarray, reach: float) -> list[int]:
    """Indices of the boxes [low, high] that come within ``reach`` of ``centre`` (per axis)."""
    inside = np.all((low - reach <= centre) & (centre <= high + reach), axis=1)
    return [int(i) for i in np.flatnonzero(inside)]


def lane_points(lane: Any, s: np.ndarray, lateral: float) -> np.ndarray:
    """(K, 2) points of a highway-env lane at longitudinal positions ``s``, in its frame."""
    return np.array([lane.position(float(si), lateral) for si in s], dtype=np.float64)


def _flip(points: np.ndarray) -> np.ndarray:
    """highway-env's (x, y down) as the driving world's (x, y up)."""
    return points * np.array([1.0, -1.0])


class HighwayAdapterEnv(gym.Env):
    """A highway-env scenario with the driving world's observation Dict (see the module's doc).

    Actions, reward, terminations and truncations are highway-env's: its discrete meta-actions
    (``action="discrete"``) or ``ContinuousAction`` (``action="continuous"``). ``info`` is
    highway-env's (``speed``, ``crashed``, ``rewards``, …) with ``collision`` (= ``crashed``,
    the driving world's name) and ``is_success`` where the scenario defines it (its own
    ``is_success``, or arriving at the destination of ``intersection-v0``).

    A highway-env setting that highway-env rejects is a ``ValueError`` naming the key.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        """
        :param render_mode: None or ``"rgb_array"``: highway-env's view beside the LIDAR image.
        :param kwargs: :class:`HighwayConfig` fields: ``scenario``, ``config``, ``observations``, …
        """
        reject_unknown_keys(kwargs, [f.name for f in fields(HighwayConfig)], "highway setting")
        offscreen_pygame_without_display()
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r}: expected one of {self.metadata['render_modes']} or None")
        self.settings = settings = HighwayConfig(**kwargs)
        self.render_mode = render_mode
        ids = highway_ids()
        if settings.scenario not in ids:
            raise ValueError(f"scenario={settings.scenario!r} is not a highway-env id; known: {', '.join(ids)}")
        valid = _default_config(settings.scenario)
        reject_unknown_keys(settings.config, valid, "highway-env config key", f" for {settings.scenario}")
        self._default_action = dict(valid.get("action", {"type": "DiscreteMetaAction"}))
        if int({**valid, **settings.config}.get("controlled_vehicles", 1)) != 1 or \
                "MultiAgent" in str(self._default_action.get("type", "")):
            raise ValueError(f"{settings.scenario} with several controlled vehicles is not supported: "
                             "the adapter observes one ego (set config['controlled_vehicles'] = 1)")
        if settings.action == "discrete" and self._default_action.get("type") == "ContinuousAction" \
                and "action" not in settings.config:
            raise ValueError(f"{settings.scenario} has continuous actions only: use action='continuous'")
        inner_config = self._highway_config(settings.config)
        self._inner = self._guarded(lambda: make_scenario(settings.scenario, inner_config, render_mode))
        self.metadata = {**self.metadata, "render_fps": int(self._inner.config["policy_frequency"])}
        self.action_space = self._inner.action_space
        self._state_low, self._state_high = state_bounds(settings.out_lane_thres)
        self.observation_space: spaces.Space = spaces.Dict({name: self._space(name)
                                                            for name in settings.observations})
        self._stack = FrameStack(self.observation_space, settings.frame_stack)
        self.observation_space = self._stack.observation_space
        self._lidar: Any = None  # highway-env's LidarObservation, made with the first road
        self._viewer: Any = None  # highway-env's offscreen viewer of the camera
        self._road: RoadDrawing | None = None
        self._road_of: Any = None  # the highway-env road that ``_road`` draws
        self._observation: dict[str, np.ndarray] = {}
        self._dot = np.ones((2, 2), np.uint8) if settings.metres_per_pixel < 0.75 else None  # hits' size

    # ------------------------------------------------------------------ configuration
    def _highway_config(self, user_config: Mapping[str, Any]) -> dict[str, Any]:
        """highway-env's config: the user's, with the cheapest observation (the adapter reads
        the road itself) and the chosen action type over the scenario's default action."""
        s = self.settings
        config = dict(user_config)
        config["observation"] = {"type": "AttributesObservation", "attributes": []}
        base = self._default_action
        if s.action == "continuous" and base.get("type") != "ContinuousAction":
            base = {"type": "ContinuousAction"}
        config["action"] = {**base, **dict(config.get("action", {}))}
        kind = config["action"].get("type", "")
        if (s.action == "continuous") != (kind == "ContinuousAction"):
            raise ValueError(f"config['action']['type']={kind!r} does not match action={s.action!r}")
        return config

    def _guarded(self, make: Any) -> Any:
        """Run ``make``; if highway-env raises, a ValueError naming the config key responsible."""
        try:
            return make()
        except Exception as error:  # highway-env raises anything for a bad setting
            raise ValueError(self._config_error(error)) from error

    def _config_error(self, error: Exception) -> str:
        s = self.settings
        culprit = None
        for key, value in s.config.items():  # each key alone over the scenario's defaults
            env = None
            try:
                env = make_scenario(s.scenario, self._highway_config({key: value}))
                env.reset(seed=0)
            except Exception:
                culprit = key
                break
            finally:
                if env is not None:
                    env.close()
        named = f"config[{culprit!r}]={s.config[culprit]!r}" if culprit else f"config={s.config!r}"
        return f"highway-env rejects {named} for {s.scenario}: {type(error).__name__}: {error}"

    def _space(self, name: str) -> spaces.Box:
        s = self.settings
        if name == "camera":
            return spaces.Box(0, 255, (s.obs_size, s.obs_size, 1 if s.grayscale else 3), np.uint8)
        if name == "lidar":
            return spaces.Box(0, 255, (s.obs_size, s.obs_size, 3), np.uint8)
        if name == "lidar_scan":
            return spaces.Box(0.0, 1.0, (s.lidar_scan_beams,), np.float32)
        return spaces.Box(self._state_low, self._state_high, dtype=np.float32)

    # ------------------------------------------------------------------ episodes
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        _, info = self._guarded(lambda: self._inner.reset(seed=seed, options=options))
        observation = self._observe()
        observation = self._stack.reset(observation)
        return observation, self._info(info)

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        _, reward, terminated, truncated, info = self._inner.step(action)
        observation = self._observe()
        observation = self._stack.add(observation)
        return observation, float(reward), bool(terminated), bool(truncated), self._info(info)

    def _info(self, info: dict[str, Any]) -> dict[str, Any]:
        info = dict(info)
        info["collision"] = bool(info.get("crashed", False))
        if "is_success" not in info and hasattr(self._inner, "has_arrived"):
            info["is_success"] = bool(self._inner.has_arrived(self._inner.vehicle))
        return info

    # ------------------------------------------------------------------ observation
    def _observe(self) -> dict[str, np.ndarray]:
        inner = self._inner
        if inner.road is not self._road_of:  # a new road (highway-env builds one per reset)
            self._road_of, self._road = inner.road, None
        observation: dict[str, np.ndarray] = {}
        beams = {"lidar", "lidar_scan"} & set(self.settings.observations)
        distances = self._trace() if beams else np.zeros(0)  # one trace for both keys
        for name in self.settings.observations:
            if name == "camera":
                observation[name] = self._camera()
            elif name == "lidar":
                observation[name] = self._lidar_image(distances)
            elif name == "lidar_scan":
                observation[name] = self._scan(distances)
            else:
                observation[name] = self._state()
        self._observation = observation
        return observation

    def _trace(self) -> np.ndarray:
        """(cells,) distances [m] of highway-env's LIDAR sectors (sector k at angle k * 2 pi /
        cells from east, growing clockwise on screen)."""
        if self._lidar is None:
            from highway_env.envs.common.observation import LidarObservation

            s = self.settings
            self._lidar = LidarObservation(self._inner, cells=s.lidar_scan_beams,
                                           maximum_range=s.lidar_scan_range, normalize=False)
        vehicle = self._inner.vehicle
        grid = self._lidar.trace(vehicle.position, vehicle.velocity)
        return np.clip(grid[:, 0], 0.0, self.settings.lidar_scan_range)

    def _beam_sectors(self) -> np.ndarray:
        """For beam j (counter-clockwise from the ego's heading), the sector that points there."""
        n = self.settings.lidar_scan_beams
        heading = float(self._inner.vehicle.heading)
        first = math.floor(heading / (2 * math.pi / n) + 0.5)
        return (first - np.arange(n)) % n

    def _scan(self, distances: np.ndarray) -> np.ndarray:
        return (distances[self._beam_sectors()] / self.settings.lidar_scan_range).astype(np.float32)

    def _window(self) -> EgoWindow:
        s, vehicle = self.settings, self._inner.vehicle
        x, y = (float(v) for v in vehicle.position)
        return EgoWindow(x, -y, -float(vehicle.heading), s.obs_range, s.d_behind, s.obs_size)

    def _lidar_image(self, distances: np.ndarray) -> np.ndarray:
        s = self.settings
        size = s.obs_size
        window = self._window()
        vehicle = self._inner.vehicle
        angles = np.arange(len(distances)) * (2 * math.pi / len(distances))
        x, y = (float(v) for v in vehicle.position)
        ends = np.stack([x + distances * np.cos(angles), -(y + distances * np.sin(angles))], axis=1)
        seen = np.zeros((size, size), np.uint8)
        cv2.fillPoly(seen, [window.fixed(ends)], 255, cv2.LINE_8, SHIFT)
        if self._road is None:
            self._road = RoadDrawing(self._inner.road)
        ground = np.zeros((size, size), np.uint8)
        edges = np.zeros((size, size), np.uint8)
        self._road.draw(window, s.obs_range, ground, edges)
        image = np.zeros((size, size, 3), np.uint8)
        route = self._route_points()
        if len(route) > 1:  # channel 2 first: drawing it writes 0 into the other two
            cv2.polylines(image, [window.fixed(route)], False, (0, 0, 255),
                          max(1, int(round(1.0 / s.metres_per_pixel))), cv2.LINE_8, SHIFT)
        image[:, :, 1] = cv2.bitwise_and(ground, seen)
        image[:, :, 0] = cv2.bitwise_and(edges, seen)
        mark_hits(image, window.fixed(ends[distances < s.lidar_scan_range]), self._dot)
        return image

    def _route_points(self) -> np.ndarray:
        """The centre of the ego's lane from the ego to the window's front edge, continuing on the
        lanes that follow (the planned route where the ego has one), driving world frame."""
        inner, vehicle = self._inner, self._inner.vehicle
        network = inner.road.network
        lane_index = vehicle.lane_index
        lane = network.get_lane(lane_index)
        s = float(lane.local_coordinates(vehicle.position)[0])
        remaining = self.settings.obs_range - self.settings.d_behind
        route = self._plan(lane_index)
        pieces = []
        for _ in range(4):
            end = min(float(lane.length), s + remaining)
            if end > s:
                count = 2 if type(lane).__name__ == "StraightLane" else max(2, int((end - s) / LANE_SAMPLE_SPACING) + 1)
                pieces.append(lane_points(lane, np.linspace(s, end, count), 0.0))
                remaining -= end - s
            if remaining <= 0:
                break
            next_index = network.next_lane(lane_index, route=route, position=vehicle.position)
            if next_index is None or next_index == lane_index or next_index[:2] not in _roads(network):
                break
            lane_index, lane, s = next_index, network.get_lane(next_index), 0.0
        if not pieces:
            return np.zeros((0, 2))
        return _flip(np.concatenate(pieces))

    def _plan(self, lane_index: Any) -> list[Any]:
        """The ego's planned route from the road of ``lane_index`` on, or [] (a copy: highway-env's
        ``next_lane`` pops from the plan it is given)."""
        plan = getattr(self._inner.vehicle, "route", None) or []
        roads = [step[:2] for step in plan]
        return list(plan[roads.index(lane_index[:2]):]) if lane_index[:2] in roads else []

    def _state(self) -> np.ndarray:
        vehicle = self._inner.vehicle
        lane = self._inner.road.network.get_lane(vehicle.lane_index)
        s, lateral = (float(v) for v in lane.local_coordinates(vehicle.position))
        delta_yaw = float(wrap_angle(float(vehicle.heading) - float(lane.heading_at(s))))
        state = np.array([lateral, -delta_yaw, float(vehicle.speed), self._vehicle_front(lane, s)], np.float32)
        return np.minimum(np.maximum(state, self._state_low), self._state_high)

    def _vehicle_front(self, lane: Any, s: float) -> float:
        """1.0 when a car or obstacle is at most 15 m ahead of the ego (centre to centre, along
        the lane) on its lane or on the lane that follows it."""
        road, vehicle = self._inner.road, self._inner.vehicle
        lane_index = vehicle.lane_index
        ahead = [(lane_index, -s)]  # (lane, offset): a thing at s_other there is s_other + offset ahead
        to_end = float(lane.length) - s
        if to_end < VEHICLE_FRONT_DISTANCE:
            following = road.network.next_lane(lane_index, route=self._plan(lane_index), position=vehicle.position)
            if following != lane_index:
                ahead.append((following, to_end))
        for other in road.vehicles + road.objects:
            if other is vehicle:
                continue
            for index, offset in ahead:
                if other.lane_index == index:
                    along = float(road.network.get_lane(index).local_coordinates(other.position)[0]) + offset
                    if 0.0 < along <= VEHICLE_FRONT_DISTANCE:
                        return 1.0
        return 0.0

    def _camera(self) -> np.ndarray:
        s = self.settings
        if self._viewer is None:
            from highway_env.envs.common.graphics import EnvViewer

            config = dict(self._inner.config)
            config.update({"offscreen_rendering": True, "screen_width": s.obs_size, "screen_height": s.obs_size,
                           "scaling": s.obs_size / s.obs_range,
                           "centering_position": [s.d_behind / s.obs_range, 0.5]})
            self._viewer = EnvViewer(self._inner, config=config)
        self._viewer.display()
        image = np.ascontiguousarray(self._viewer.get_image(), dtype=np.uint8)
        if s.grayscale:
            return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)[:, :, None]
        return image

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        """highway-env's view, then the LIDAR image at the same height (``rgb_array``)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; make the env with render_mode='rgb_array'")
            return None
        frame = np.asarray(self._inner.render(), dtype=np.uint8)
        lidar = self._observation.get("lidar")
        if lidar is None:
            lidar = self._lidar_image(self._trace())
        return np.concatenate([frame, panel([lidar], frame.shape[0])], axis=1)

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        self._inner.close()


def offscreen_pygame_without_display() -> None:
    """highway-env draws with pygame: without a display, select SDL's offscreen driver (silent)."""
    if not has_display():
        os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")


def _roads(network: Any) -> set[tuple[str, str]]:
    return {(start, end) for start, ends in network.graph.items() for end in ends}


def _scenario(scenario: str) -> tuple[Any, dict[str, Any]]:
    """The highway-env class of a scenario id, and the keyword arguments its registration adds."""
    from gymnasium.envs.registration import load_env_creator

    spec = gym.spec(scenario)
    creator = load_env_creator(spec.entry_point) if isinstance(spec.entry_point, str) else spec.entry_point
    return creator, dict(spec.kwargs or {})


def _default_config(scenario: str) -> dict[str, Any]:
    """The scenario's default highway-env config (its keys are the valid ones)."""
    creator, kwargs = _scenario(scenario)
    return {**creator.default_config(), **kwargs.get("config", {})}


def make_scenario(scenario: str, config: Mapping[str, Any], render_mode: str | None = None) -> Any:
    """highway-env's env of ``scenario`` with ``config`` over its registered one, made directly
    (``gym.make`` would rewrite the errors of a bad setting and add checker wrappers)."""
    creator, kwargs = _scenario(scenario)
    kwargs["config"] = {**kwargs.get("config", {}), **config}
    return creator(**kwargs, render_mode=render_mode)
