"""``sb3_cv_rl/Driving-v0`` and ``sb3_cv_rl/DrivingBook-v0``: the 2D driving world as a Gymnasium env."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_cv_rl.envs.driving.config import BOOK_SETTINGS, DrivingConfig
from sb3_cv_rl.envs.driving.rendering import Window, panel
from sb3_cv_rl.envs.driving.road import build_town
from sb3_cv_rl.envs.driving.route import Route, heading_error
from sb3_cv_rl.envs.driving.sensors import SENSORS, Scene, Sensor
from sb3_cv_rl.envs.driving.simulation import Simulation
from sb3_cv_rl.envs.frame_stack import FrameStack

#: The keys of ``info`` after ``step`` (``reset`` gives the same ones but ``rewards``).
INFO_KEYS = ("route_completion", "collision", "distance", "speed", "lateral_distance",
             "is_success", "rewards")


class DrivingEnv(gym.Env):
    """
    ## Description
    A small 2D town in pymunk, seen through the sensors gym-carla gives a CARLA car: a forward
    dashcam, a bird-eye LIDAR image and a state vector. The ego car (4.5 x 2.0 m, kinematic
    bicycle model) follows a route along lane centres while traffic cars drive their own random
    routes, keep their distance (IDM) and take turns at intersections. Maps (``town=``): ``grid``
    (the default, also called ``Town03``: a 4 x 4 grid of two-lane roads, lanes 3.5 m wide, 4-way
    and T intersections, curved corners, kerbs and buildings, about 270 m across), ``loop`` (a
    closed circuit with curves) and ``random`` (a closed track drawn from the episode's seed).

    The observation, action, reward and episode end follow gym-carla, so the book's DQN setup
    carries over; it runs thousands of steps per second on one CPU core instead of 10-20.

    ## Action Space
    ``discrete=True`` (default): ``Discrete(len(discrete_acc) * len(discrete_steer))``; action ``i``
    is acceleration ``discrete_acc[i // n_steer]`` m/s^2 and steering command
    ``discrete_steer[i % n_steer]``. The book's values ``[-1, 0, 1]`` x ``[-0.3, 0, 0.3]`` give 9.
    ``discrete=False``: ``Box(-1, 1, (2,), float32)``, [acceleration, steering] scaled linearly
    to ``continuous_accel_range`` and ``continuous_steer_range``. A steering command of 1 is a
    wheel angle of ``max_steer_angle`` (1.22 rad); the car does not reverse. ``action_repeat=k``
    (default 1) holds every action for k steps of ``dt`` (fewer where the episode ends first):
    the step's reward and ``info["rewards"]`` sum theirs, and the sensors observe once, after
    the last, so a step costs one observation for k steps of driving.

    ## Observation Space
    A ``Dict`` holding the keys named in ``observations`` (default camera, lidar, state); images
    are ``obs_size`` pixels a side (default 64; 256 with the book's params):
    - ``camera``: (S, S, 3) uint8, 0-255: forward dashcam, ``camera_fov`` 110 deg, road ahead
      in perspective with lane markings, kerbs, and cars, walkers and buildings with height.
    - ``lidar``: (S, S, 3) uint8, 0 or 255: LIDAR image of the ``obs_range`` (32 m) square,
      ``d_behind`` (12 m) of it behind the car, forward up. Channel 0: obstacle points (rays'
      hits on cars, walkers and buildings, and the kerbs where the rays reach them: the roof
      LIDAR sees over kerbs); 1: drivable ground the rays reach; 2: the route's waypoints.
    - ``birdeye``: (S, S, 3) uint8, 0-255: semantic top-down view of the same square (roads,
      lane lines, route blue, traffic green, walkers orange, ego red).
    - ``lidar_scan``: (``lidar_scan_beams``,) float32 in [0, 1]: 240 beam distances over
      ``lidar_scan_range`` (50 m) / 50 m, beam 0 straight ahead, counter-clockwise.
    - ``state``: (4,) float32 in [-out_lane_thres, -1, -5, 0] .. [out_lane_thres, 1, 30, 1]
      (clipped): ``lateral_distance`` [m] from the route's lane centre (positive to the right),
      ``-delta_yaw`` [rad] (delta_yaw positive when the car points right of the lane), speed
      [m/s], ``vehicle_front`` (1 when a car or walker is ahead in the lane within 15 m).
    - ``route``: (3,) float32 in [0, -1, 0] .. [1, 1, 1]: the map's next connector lane of the
      route (intersection or corner): distance to it / 50 m (clipped; 0 on it, 1 when none is
      that close), its turn / pi (positive to the left), 1 when other lanes cross it.

    ``frame_stack=N`` (default 1) stacks the last N frames of every key along its channel axis,
    oldest first: images (S, S, 3N), ``state`` (4N,); ``reset`` fills the stack with the first
    frame. Stacked frames show motion: a car crossing ahead, the ego's own acceleration.

    ## Starting State
    ``task_mode="random"``: the ego stands still at a random place on a random road lane, with a
    route of ``route_length`` (600) m whose turns are drawn from the seed; ``"fixed"``: always the
    same start (the route still varies). Traffic cars start on random lanes at least 12 m apart.

    ## Rewards
    gym-carla's: ``200 * r_collision + lspeed_lon + 10 * r_fast + r_out + 5 * r_steer
    + 0.2 * r_lat - 0.1``, with ``r_collision`` -1 on a collision, ``lspeed_lon`` the speed along
    the lane [m/s], ``r_fast`` -1 above ``desired_speed``, ``r_out`` -1 when
    ``|lateral_distance| > out_lane_thres``, ``r_steer = -steer^2`` and
    ``r_lat = -|steer| * lspeed_lon^2``. ``info["rewards"]`` holds these terms.
    ``reward_weights`` changes the weights by term name, e.g. ``{"r_collision": 1000}``
    (``constant`` is the -0.1); the default is gym-carla's.

    ## Episode End
    Terminated: a collision with a car, walker, kerb or building; ``|lateral_distance|`` beyond
    ``out_lane_thres`` (2 m); the end of the route reached (``is_success``). Truncated: after
    ``max_time_episode`` (1000) steps of ``dt``, which is also the registered ``max_episode_steps`` (pass
    ``max_episode_steps`` to ``gym.make`` as well to go beyond it).

    ## Information
    ``step`` returns ``info`` with: ``route_completion`` (0-1, share of the route driven),
    ``collision`` (False, or what was hit: "vehicle", "walker", "kerb", "building"),
    ``distance`` (m driven along the route), ``speed`` (m/s), ``lateral_distance`` (m),
    ``is_success`` (the route's end reached), ``rewards`` (the reward terms, a dict).
    ``reset`` returns the same keys but ``rewards``.

    ## Arguments
    Every field of :class:`~sb3_cv_rl.envs.driving.config.DrivingConfig` (gym-carla's names and
    units), as keyword arguments or as a gym-carla ``params`` dict::

        gym.make("sb3_cv_rl/Driving-v0", number_of_vehicles=20, observations=("camera", "state"))
        gym.make("sb3_cv_rl/Driving-v0", params=BOOK_PARAMS)  # the book's dict, verbatim

    CARLA-only keys (``port``, ``pixor``, ...) are ignored with one warning; other unknown keys
    and values out of range raise ``ValueError``. ``render_mode="rgb_array"`` returns the panel
    bird-eye | LIDAR | dashcam, each ``display_size`` pixels; ``"human"`` shows it in a window.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(self, render_mode: str | None = None, params: Mapping[str, Any] | None = None,
                 **kwargs: Any) -> None:
        """
        :param render_mode: None, ``"rgb_array"`` or ``"human"``.
        :param params: a gym-carla ``params`` dict (e.g. ``BOOK_PARAMS``); keyword arguments
            override it.
        :param kwargs: :class:`DrivingConfig` fields.
        """
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r}: expected one of "
                             f"{self.metadata['render_modes']} or None")
        self.config = config = DrivingConfig.from_params(params, **kwargs)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / (config.dt * config.action_repeat)))}
        self.sensors: dict[str, Sensor] = {name: SENSORS[name](config) for name in config.observations}
        self.observation_space: spaces.Space = spaces.Dict({name: s.space() for name, s in self.sensors.items()})
        self._stack = FrameStack(self.observation_space, config.frame_stack)
        self.observation_space = self._stack.observation_space
        if config.discrete:
            self.action_space: spaces.Space = spaces.Discrete(config.n_actions)
        else:
            self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        # the town and everything that moves in it: built once, or at every reset for town="random"
        self._simulation = Simulation(build_town(config.town, np.random.default_rng(0)), config)
        # the episode: the ego's route, and where the ego is on it (set by reset and step)
        self._route_or_none: Route | None = None
        self._steps = 0
        self._progress = 0.0  # [m] along the route
        self._lateral = 0.0  # [m] from the route's lane centre, positive to the right
        self._lane_heading = 0.0  # [rad] of the route's lane at the ego
        self._delta_yaw = 0.0  # [rad] the ego's heading error, positive pointing right of the lane
        self._vehicle_front = 0.0
        self._collision: str | bool = False
        self._observation: dict[str, np.ndarray] = {}
        self._last_scene: Scene | None = None
        self._render_sensors: dict[str, Sensor] | None = None
        self._window: Window | None = None

    @property
    def _route(self) -> Route:
        if self._route_or_none is None:
            raise RuntimeError("call reset() before step(): the episode has no route yet")
        return self._route_or_none

    # ------------------------------------------------------------------ episodes
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        c, rng = self.config, self.np_random
        if c.town == "random":
            self._simulation = Simulation(build_town(c.town, rng), c)
        network = self._simulation.network
        if c.task_mode == "fixed":
            lane, s = network.road_lanes[0], 5.0
        else:
            lane = int(network.road_lanes[int(rng.integers(len(network.road_lanes)))])
            s = float(rng.uniform(2.0, network.lanes[lane].length - 2.0))
        self._route_or_none = route = Route.plan(network, lane, s, c.route_length, rng)
        x, y, heading = (float(v[0]) for v in network.poses(np.array([lane]), np.array([s])))
        ahead = [(float(px), float(py)) for px, py in route.waypoints(0.0, 3, 6.0)[:, :2]]
        self._simulation.start((x, y, heading), ahead, rng)
        self._steps = 0
        self._progress = 0.0
        self._collision = False
        self._measure_lane()
        observation = self._observe()
        observation = self._stack.reset(observation)
        info = self._info()
        del info["rewards"]
        if self.render_mode == "human":
            self.render()
        return observation, info

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Hold ``action`` for ``action_repeat`` steps of ``dt`` (fewer where the episode ends
        first), summing their rewards and reward terms, then observe."""
        acceleration, steer = self._decode(action)
        reward = 0.0
        rewards: dict[str, float] = {}
        for _ in range(self.config.action_repeat):
            hit = self._simulation.step(acceleration, steer, self._route.lane_at(self._progress), self.np_random)
            self._collision = hit if hit is not None else False
            self._steps += 1
            self._measure_lane()
            step_reward, step_rewards = self._reward(steer)
            reward += step_reward
            rewards = {term: rewards.get(term, 0.0) + value for term, value in step_rewards.items()}
            terminated = self._is_terminated()
            truncated = not terminated and self._is_truncated()
            if terminated or truncated:
                break
        observation = self._observe()
        observation = self._stack.add(observation)
        info = self._info()
        info["rewards"] = rewards
        if self.render_mode == "human":
            self.render()
        return observation, reward, terminated, truncated, info

    def _reward(self, steer: float) -> tuple[float, dict[str, float]]:
        """gym-carla's reward and its terms (see the class's doc)."""
        c, ego = self.config, self._simulation.ego
        lspeed_lon = ego.speed * math.cos(ego.heading - self._lane_heading)
        rewards = {
            "r_collision": -1.0 if self._collision else 0.0,
            "lspeed_lon": lspeed_lon,
            "r_fast": -1.0 if lspeed_lon > c.desired_speed else 0.0,
            "r_out": -1.0 if abs(self._lateral) > c.out_lane_thres else 0.0,
            "r_steer": -steer**2,
            "r_lat": -abs(steer) * lspeed_lon**2,
        }
        weights = c.reward_weights
        reward = sum(weights[term] * value for term, value in rewards.items()) + weights["constant"]
        return float(reward), rewards

    def _is_success(self) -> bool:
        return self._progress >= self._route.length and not self._collision

    def _is_terminated(self) -> bool:
        """A collision, the ego out of its lane, or the route's end reached."""
        return bool(self._collision) or abs(self._lateral) > self.config.out_lane_thres or self._is_success()

    def _is_truncated(self) -> bool:
        """The time limit reached."""
        return self._steps >= self.config.max_time_episode

    def _decode(self, action: Any) -> tuple[float, float]:
        """(acceleration, steering command) of an action.

        :raises ValueError: an action outside the action space's integers, or a continuous action
            that is not two finite numbers, naming the value.
        """
        c = self.config
        if c.discrete:
            n_steer = len(c.discrete_steer)
            n_actions = len(c.discrete_acc) * n_steer
            values = np.asarray(action, dtype=np.float64).reshape(-1)
            value = float(values[0]) if values.size == 1 else math.nan
            index = int(value) if math.isfinite(value) and value == int(value) else -1
            if not 0 <= index < n_actions:
                raise ValueError(f"action {action!r} is not one of the {n_actions} discrete actions 0..{n_actions - 1}")
            return c.discrete_acc[index // n_steer], c.discrete_steer[index % n_steer]
        a = np.asarray(action, dtype=np.float64)
        if a.size != 2 or not np.isfinite(a).all():
            raise ValueError(f"action {action!r} must be two finite numbers [acceleration, steering] in [-1, 1]")
        a = np.clip(a.reshape(2), -1.0, 1.0)
        (a_low, a_high), (s_low, s_high) = c.continuous_accel_range, c.continuous_steer_range
        return (float(a_low + (a[0] + 1) * 0.5 * (a_high - a_low)),
                float(s_low + (a[1] + 1) * 0.5 * (s_high - s_low)))

    # ------------------------------------------------------------------ measurements
    def _measure_lane(self) -> None:
        """Route progress, lateral distance, heading error and vehicle_front of the ego now."""
        ego = self._simulation.ego
        self._progress, self._lateral, self._lane_heading = self._route.project_point(
            ego.x, ego.y, self._progress - 1.0, self._progress + 2.0 + ego.speed * self.config.dt)
        self._delta_yaw = heading_error(ego.heading, self._lane_heading)
        self._vehicle_front = self._simulation.vehicle_front(self._route, self._progress)

    def _make_scene(self) -> Scene:
        sim, ego = self._simulation, self._simulation.ego
        state = np.array([self._lateral, -self._delta_yaw, ego.speed, self._vehicle_front])
        return Scene(self.config, sim.world, sim.raster, (ego.x, ego.y, ego.heading), sim.history,
                     sim.walkers.xy, self._route, self._progress, state, sim.walls)

    def _observe(self) -> dict[str, np.ndarray]:
        self._last_scene = scene = self._make_scene()
        self._observation = {name: sensor.observe(scene) for name, sensor in self.sensors.items()}
        return self._observation

    def _info(self) -> dict[str, Any]:
        return {
            "route_completion": float(min(max(self._progress / self._route.length, 0.0), 1.0)),
            "collision": self._collision,
            "distance": float(self._progress),
            "speed": float(self._simulation.ego.speed),
            "lateral_distance": float(self._lateral),
            "is_success": self._is_success(),
            "rewards": {},
        }

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        """The panel bird-eye | LIDAR | dashcam (``rgb_array``), or show it (``human``)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; "
                            "make the env with render_mode='rgb_array' or 'human'")
            return None
        if self._last_scene is None:
            raise RuntimeError("call reset() before render(): there is nothing to draw yet")
        if self._render_sensors is None:
            self._render_sensors = {name: SENSORS[name](self.config)
                                    for name in ("birdeye", "lidar", "camera")}
        views = []
        for name in ("birdeye", "lidar", "camera"):
            if name in self._observation:
                views.append(self._observation[name])
            else:
                views.append(self._render_sensors[name].observe(self._last_scene))
        frame = panel(views, self.config.display_size)
        if self.render_mode == "rgb_array":
            return frame
        if self._window is None:
            self._window = Window("sb3_cv_rl driving")
        self._window.show(frame, self.metadata["render_fps"])
        return None

    def close(self) -> None:
        if self._window is not None:
            self._window.close()
            self._window = None


class DrivingBookEnv(DrivingEnv):
    """``sb3_cv_rl/DrivingBook-v0``: :class:`DrivingEnv` with the book's settings (256-pixel
    sensors, 10 cars, the ``Town03``-like default town, actions [-1, 0, 1] x [-0.3, 0, 0.3]).

    Keyword arguments and ``params`` override the book's values.
    """

    def __init__(self, render_mode: str | None = None, params: Mapping[str, Any] | None = None,
                 **kwargs: Any) -> None:
        super().__init__(render_mode=render_mode, params={**BOOK_SETTINGS, **(params or {})}, **kwargs)
