"""The driving world's geometry and physics: LIDAR, lane errors, vehicle_front, collisions, traffic."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sb3_cv_rl.envs.driving import DrivingEnv
from sb3_cv_rl.envs.driving.geometry import CellGrid, box_corners, cast_rays, wrap_angle
from sb3_cv_rl.envs.driving.road import grid_town, loop_town, random_town
from sb3_cv_rl.envs.driving.route import Route, heading_error
from sb3_cv_rl.envs.driving.vehicles import CAR_LENGTH, CAR_WIDTH


def place_traffic_car(env: DrivingEnv, index: int, lane: int, s: float) -> None:
    traffic = env._simulation.traffic
    traffic.lane[index], traffic.s[index], traffic.speed[index] = lane, s, 0.0
    traffic._update_poses()
    env._simulation.history.append(traffic.corners())


# ---------------------------------------------------------------------- LIDAR
@pytest.mark.parametrize("distance", [3.0, 7.3, 24.9])
def test_lidar_beam_against_a_wall_returns_its_distance(distance):
    wall = np.array([[distance, -50.0, distance, 50.0]])  # a wall across the x axis
    beams = cast_rays((0.0, 0.0), 0.0, 240, 50.0, wall)
    assert beams[0] == pytest.approx(distance, abs=1e-9)  # beam 0 points along +x
    angle = 2 * math.pi * 10 / 240
    assert beams[10] == pytest.approx(distance / math.cos(angle), abs=1e-9)
    assert beams[120] == 50.0  # pointing away: nothing hit


def car_parked_ahead(sensor: str, distance: float, **config) -> tuple[DrivingEnv, np.ndarray]:
    """The fixed start with the one traffic car parked ``distance`` metres ahead in the ego's
    lane: the env and what ``sensor`` sees."""
    env = DrivingEnv(observations=(sensor,), number_of_vehicles=1, task_mode="fixed", **config)
    env.reset(seed=0)
    lane, lane_s, _ = env._route.lane_at(env._progress)
    place_traffic_car(env, 0, lane, lane_s + distance)
    return env, env._observe()[sensor]


def test_lidar_scan_sees_a_car_parked_ahead():
    env, beams = car_parked_ahead("lidar_scan", 10.0)
    assert beams[0] * 50.0 == pytest.approx(10.0 - CAR_LENGTH / 2, abs=1e-6)
    # the kerb 1.75 m to the right of the lane centre (beam 180 of 240 points right)
    assert beams[180] * 50.0 == pytest.approx(env._simulation.network.lane_width / 2, abs=1e-6)


def test_lidar_image_marks_a_car_parked_ahead_where_its_rays_stop():
    from sb3_cv_rl.envs.driving.sensors import EgoWindow

    env, image = car_parked_ahead("lidar", 10.0)
    config = env.config
    window = EgoWindow(0.0, 0.0, 0.0, config.obs_range, config.d_behind, config.obs_size)
    col, row = int(round(window.ego_col)), window.ego_row
    # the car's rear, 10 m - half a car ahead, is up the image (forward is up), 0.5 m a pixel
    expected_row = row - (10.0 - CAR_LENGTH / 2) / config.metres_per_pixel
    column = image[:, col - 1:col + 2, 0].max(axis=1)  # the hits straight ahead, red channel
    hits = np.flatnonzero(column[:int(row)])  # ahead of the ego
    assert len(hits) > 0 and abs(hits.max() - expected_row) <= 1.5
    # nothing is hit between the car's nose and the parked car, and the rays reach that ground
    assert not column[int(expected_row) + 2:int(row)].any()
    assert image[int(expected_row) + 2:int(row) - 2, col, 1].all()


@pytest.mark.parametrize("distance", [10.0, 15.0])
def test_dashcam_draws_a_car_ahead_at_the_pinhole_size_and_place(distance):
    """A pinhole camera of focal length f = (S / 2) / tan(fov / 2) pixels, 1.7 m up and 0.8 m
    ahead of the car's centre, sees the 2 m wide rear of a car z metres away f * 2 / z pixels
    wide, its bottom edge f * 1.7 / z pixels below the image centre."""
    size = 256
    _, empty = car_parked_ahead("camera", -25.0, obs_size=size)  # behind, out of view
    env, seen = car_parked_ahead("camera", distance, obs_size=size)
    changed = np.abs(seen.astype(int) - empty.astype(int)).sum(axis=2) > 0
    rows, cols = np.nonzero(changed)
    focal = (size / 2) / math.tan(math.radians(env.config.camera_fov) / 2)
    z = distance - CAR_LENGTH / 2 - 0.8
    assert cols.max() - cols.min() + 1 == pytest.approx(focal * CAR_WIDTH / z, abs=1.5)
    assert rows.max() == pytest.approx(size / 2 - 0.5 + focal * 1.7 / z, abs=1.5)


def test_numpy_and_pymunk_lidar_backends_agree():
    scans = []
    for backend in ("numpy", "pymunk"):
        env = DrivingEnv(observations=("lidar_scan",), lidar_backend=backend, number_of_vehicles=15)
        env.reset(seed=5)
        run = []
        for step in range(60):
            obs, _, terminated, truncated, _ = env.step(7 if step % 10 else 4)
            run.append(obs["lidar_scan"])
            if terminated or truncated:
                break
        scans.append(np.array(run))
    assert scans[0].shape == scans[1].shape
    close = np.isclose(scans[0], scans[1], atol=1e-5)
    assert close.mean() > 0.999  # grazing a corner exactly may differ in a beam or two
    assert (scans[0] < 1.0).any()


# ---------------------------------------------------------------------- dashcam
def test_dashcam_sees_the_same_with_every_wall_within_reach():
    """Each cell of the wall grid leaves out the walls that have the whole cell behind them; the
    camera image must be what it is with every wall within reach of the cell."""
    env = DrivingEnv(observations=("camera",), number_of_vehicles=5)
    env.reset(seed=3)
    walls = env._simulation.walls
    within_reach = CellGrid(env._simulation.network.bounds, walls.CELL, walls.ends, 50.0, rows=walls.table).cells
    pruned = walls.grid.cells
    assert sum(map(len, pruned)) < 0.8 * sum(map(len, within_reach))  # it leaves some out
    rng = np.random.default_rng(0)
    for _ in range(150):
        observation, _, terminated, truncated, _ = env.step(int(rng.integers(9)))
        walls.grid.cells = within_reach
        try:
            expected = env.sensors["camera"].observe(env._last_scene)
        finally:
            walls.grid.cells = pruned
        assert np.array_equal(observation["camera"], expected)
        if terminated or truncated:
            env.reset()


# ---------------------------------------------------------------------- lane errors
def test_lateral_distance_and_delta_yaw_on_a_straight_lane():
    env = DrivingEnv(observations=("state",), number_of_vehicles=0, task_mode="fixed")
    env.reset(seed=0)
    ego = env._simulation.ego
    lane_heading = env._lane_heading
    x0, y0 = ego.x, ego.y
    right = np.array([math.sin(lane_heading), -math.cos(lane_heading)])
    for offset, turn in [(0.8, 0.1), (-1.2, -0.3), (0.0, 0.0)]:
        ego.x, ego.y = x0 + offset * right[0], y0 + offset * right[1]
        ego.heading = lane_heading + turn  # turn > 0: pointing left of the lane
        env._progress = 0.0
        env._measure_lane()
        assert env._lateral == pytest.approx(offset, abs=1e-9)  # positive to the right
        assert env._delta_yaw == pytest.approx(-turn, abs=1e-9)  # positive pointing right
        state = env._observe()["state"]
        assert state[0] == pytest.approx(offset, abs=1e-6)
        assert state[1] == pytest.approx(turn, abs=1e-6)  # the state holds -delta_yaw


@pytest.mark.parametrize("turn_sign", [-1, 1])
def test_lateral_distance_and_delta_yaw_on_a_curved_lane(turn_sign):
    network = grid_town()
    connector = next(lane for lane in network.lanes if lane.is_connector
                     and np.sign(lane.turn) == turn_sign and math.isfinite(lane.radius))
    before, after = connector.predecessors[0], connector.successors[0]
    route = Route(network, [before, connector.index, after], 0.0, 50.0)
    # the arc's centre, and a point part-way round it
    start, h0 = connector.points[0], connector.headings[0]
    centre = start + turn_sign * connector.radius * np.array([-math.sin(h0), math.cos(h0)])
    swept = 0.4 * connector.turn
    tangent = h0 + swept
    radial = np.array([math.cos(tangent - turn_sign * math.pi / 2),
                       math.sin(tangent - turn_sign * math.pi / 2)])
    for offset in (-0.9, 0.0, 0.7):  # positive: to the right of the lane
        # for a right turn the centre is on the right, so moving right is moving inwards
        radius = connector.radius + turn_sign * offset
        point = centre + radius * radial
        s_hint = network.lanes[before].length + 0.4 * connector.length
        s, lateral, heading = route.project_point(point[0], point[1], s_hint - 3, s_hint + 3)
        assert lateral == pytest.approx(offset, abs=2e-3)
        assert heading == pytest.approx(tangent, abs=2e-3)
        assert s == pytest.approx(s_hint, abs=0.05 + abs(offset * 0.4 * connector.turn))
        assert heading_error(tangent - 0.2, heading) == pytest.approx(0.2, abs=2e-3)


def test_next_connector_is_the_first_connector_lane_at_or_after_the_progress():
    network = grid_town()
    connector = next(lane for lane in network.lanes if lane.is_connector)
    before, after = connector.predecessors[0], connector.successors[0]
    route = Route(network, [before, connector.index, after], 0.0, 50.0)
    before_length = network.lanes[before].length
    assert route.next_connector(0.0) == 1
    assert route.next_connector(before_length - 0.5) == 1
    assert route.next_connector(before_length + 0.5 * connector.length) == 1  # on it
    assert route.next_connector(before_length + connector.length + 1.0) is None  # past it: no other
    assert route.next_connector(0.0, lanes_ahead=2) == 1 and route.next_connector(0.0, lanes_ahead=1) is None


# ---------------------------------------------------------------------- vehicle_front
def test_vehicle_front_turns_on_within_15_m_and_off_beyond():
    env = DrivingEnv(observations=("state",), number_of_vehicles=2, task_mode="fixed")
    env.reset(seed=0)
    lane, lane_s, _ = env._route.lane_at(env._progress)
    place_traffic_car(env, 1, env._simulation.network.reverse[lane], 1.0)  # far away, the other way
    readings = []
    for gap in (20.0, 16.0, 14.5, 8.0, -6.0):
        place_traffic_car(env, 0, lane, lane_s + gap)
        env._measure_lane()
        readings.append(env._observe()["state"][3])
    assert readings == [0.0, 0.0, 1.0, 1.0, 0.0]
    # a car in the oncoming lane beside the route is not "in front"
    opposite = env._simulation.network.reverse[lane]
    length = env._simulation.network.lanes[lane].length
    place_traffic_car(env, 0, opposite, length - lane_s - 8.0)
    env._measure_lane()
    assert env._observe()["state"][3] == 0.0


def test_vehicle_front_comes_on_as_the_ego_closes_in():
    env = DrivingEnv(observations=("state",), number_of_vehicles=1, task_mode="fixed")
    env.reset(seed=0)
    lane, lane_s, _ = env._route.lane_at(env._progress)
    place_traffic_car(env, 0, lane, lane_s + 30.0)
    env._simulation.traffic.desired_speed[:] = 0.0  # a car standing in the lane
    seen = []
    for _ in range(60):
        obs, _, terminated, _, info = env.step(7)  # drive towards it
        seen.append(obs["state"][3])
        if terminated:
            break
    assert seen[0] == 0.0 and max(seen) == 1.0


# ---------------------------------------------------------------------- collisions
def test_positive_steering_turns_right_as_in_carla():
    env = DrivingEnv(observations=("state",), number_of_vehicles=0, task_mode="fixed")
    env.reset(seed=0)
    heading = env._simulation.ego.heading
    for _ in range(5):
        env.step(8)  # accelerate, steer +0.3
    assert env._simulation.ego.heading < heading
    assert env._lateral > 0 and env._delta_yaw > 0


def test_hitting_the_kerb_terminates_with_the_collision_in_info():
    env = DrivingEnv(observations=("state",), number_of_vehicles=0, task_mode="fixed")
    env.reset(seed=0)
    for _ in range(100):
        _, reward, terminated, truncated, info = env.step(8)  # accelerate, steer right
        if terminated or truncated:
            break
    assert terminated and not truncated
    assert info["collision"] == "kerb"
    assert info["rewards"]["r_collision"] == -1.0 and reward < -150


def test_driving_into_a_car_terminates_with_vehicle_collision():
    env = DrivingEnv(observations=("state",), number_of_vehicles=1, task_mode="fixed")
    env.reset(seed=0)
    lane, lane_s, _ = env._route.lane_at(env._progress)
    place_traffic_car(env, 0, lane, lane_s + 20.0)
    env._simulation.traffic.desired_speed[:] = 0.0
    for _ in range(100):
        _, _, terminated, truncated, info = env.step(7)
        if terminated or truncated:
            break
    assert terminated and info["collision"] == "vehicle"


def test_every_vehicle_collision_is_with_a_real_car():
    """pymunk only holds the cars near the ego; the others must not linger where they were."""
    hits = 0
    for seed in range(6):
        env = DrivingEnv(observations=("state",), number_of_vehicles=30, number_of_walkers=4)
        env.reset(seed=seed)
        env.action_space.seed(seed)
        for _ in range(1500):
            _, _, terminated, truncated, info = env.step(env.action_space.sample() if _ % 4 else 7)
            if info["collision"] == "vehicle":
                hits += 1
                ego = box_corners(np.array([env._simulation.ego.x]), np.array([env._simulation.ego.y]),
                                  np.array([env._simulation.ego.heading]), CAR_LENGTH + 0.6, CAR_WIDTH + 0.6)[0]
                assert any(boxes_overlap(ego, car) for car in env._simulation.traffic.corners())
            if terminated or truncated:
                env.reset()
        ego = env._simulation.ego
        far = np.abs(env._simulation.traffic.poses[:, :2] - (ego.x, ego.y)).sum(axis=1) > 30.0
        for body, is_far in zip(env._simulation.world.vehicle_bodies, far):
            if is_far:
                assert body.position.x > 1e5  # parked
    assert hits > 0


def boxes_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test of two convex quadrilaterals (4, 2)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for nx, ny in np.stack([-edges[:, 1], edges[:, 0]], axis=1):
            pa, pb = a @ (nx, ny), b @ (nx, ny)
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


@pytest.mark.parametrize("seed", [0, 1])
def test_traffic_cars_never_collide_with_each_other(seed):
    env = DrivingEnv(observations=("state",), number_of_vehicles=20, number_of_walkers=6,
                     task_mode="fixed")
    env.reset(seed=seed)
    traffic = env._simulation.traffic
    start_lanes = traffic.lane.copy()
    speeds, crossings = [], 0
    for _ in range(3000):
        previous = traffic.lane.copy()
        env.step(1)  # the ego brakes and stays where it is: traffic drives round it
        crossings += int(np.sum(env._simulation.network.is_connector[traffic.lane] & (traffic.lane != previous)))
        speeds.append(traffic.speed.mean())
        corners = traffic.corners()
        centres = traffic.poses[:, :2]
        close = np.hypot(*(centres[:, None] - centres[None]).transpose(2, 0, 1)) < CAR_LENGTH + 0.5
        for i, j in zip(*np.nonzero(np.triu(close, 1))):
            assert not boxes_overlap(corners[i], corners[j]), f"cars {i} and {j} collided"
    assert np.mean(speeds) > 2.0  # they did drive
    assert crossings > 40  # through many intersections and corners
    assert not np.array_equal(traffic.lane, start_lanes)


# IDM by hand, with the model's constants: a = 2 * (1 - (v/v0)^4 - (s*/gap)^2), limited to [-9, 2],
# s* = 2 + max(0, v * (1.2 + (v - v_leader) / (2 * sqrt(2 * 3))))
@pytest.mark.parametrize("speed, desired, gap, leader_speed, expected", [
    (4.0, 8.0, math.inf, 0.0, 2.0 * (1 - 0.5**4)),  # free road: 1.875
    (0.0, 8.0, math.inf, 0.0, 2.0),  # at rest, free road: full acceleration
    (8.0, 8.0, math.inf, 0.0, 0.0),  # at the desired speed
    (8.0, 10.0, 30.0, 8.0, 2.0 * (1 - 0.8**4 - (11.6 / 30.0) ** 2)),  # following at the same speed: 0.8818
    (6.0, 10.0, 20.0, 2.0, 2.0 * (1 - 0.6**4 - ((2 + 6 * (1.2 + 4 / (2 * math.sqrt(6)))) / 20.0) ** 2)),
    (10.0, 10.0, 5.0, 0.0, -9.0),  # closing fast on a stopped car: the braking limit
])
def test_idm_acceleration_against_hand_computed_values(speed, desired, gap, leader_speed, expected):
    from sb3_cv_rl.envs.driving.vehicles import idm_acceleration

    result = idm_acceleration([speed], [desired], [gap], [leader_speed])
    assert result[0] == pytest.approx(expected, abs=1e-9)


def test_a_car_behind_a_stopped_leader_comes_to_rest_at_the_idm_minimum_gap():
    """At rest the IDM's wanted gap is s0 = 2 m, and a = 0 exactly there: the car stops 2 m
    (bumper to bumper) behind whatever stands ahead."""
    from sb3_cv_rl.envs.driving import vehicles
    from sb3_cv_rl.envs.driving.road import grid_town

    network = grid_town()
    traffic = vehicles.Traffic(network, 1, mean_speed=8.0)
    traffic.spawn(np.random.default_rng(0), [])
    lane = int(network.road_lanes[0])
    leader_s = network.lanes[lane].length - 20.0
    traffic.lane[0], traffic.s[0], traffic.speed[0], traffic.desired_speed[0] = lane, 5.0, 8.0, 8.0
    stopped = (np.array([lane]), np.array([leader_s]), np.array([0.0]), np.array([CAR_LENGTH]))
    rng = np.random.default_rng(0)
    for _ in range(600):  # 60 s
        traffic.step(0.1, rng, stopped, set())
    gap = leader_s - traffic.s[0] - CAR_LENGTH
    assert traffic.speed[0] == pytest.approx(0.0, abs=1e-3)
    assert gap == pytest.approx(vehicles.IDM_MIN_GAP, abs=0.05)


def test_box_corners_are_a_car():
    corners = box_corners(np.array([1.0]), np.array([2.0]), np.array([math.pi / 2]), CAR_LENGTH, CAR_WIDTH)[0]
    np.testing.assert_allclose(corners[0], [1.0 - CAR_WIDTH / 2, 2.0 + CAR_LENGTH / 2], atol=1e-12)
    assert np.hypot(*(corners[0] - corners[2])) == pytest.approx(math.hypot(CAR_LENGTH, CAR_WIDTH))


# ---------------------------------------------------------------------- towns
@pytest.mark.parametrize("make", [grid_town, loop_town, lambda: random_town(np.random.default_rng(4))])
def test_towns_are_closed_lane_graphs_with_exact_headings(make):
    network = make()
    for lane in network.lanes:
        assert lane.successors, "every lane leads somewhere"
        for nxt in lane.successors:
            np.testing.assert_allclose(network.lanes[nxt].points[0], lane.points[-1], atol=1e-9)
            assert abs(math.remainder(network.lanes[nxt].headings[0] - lane.headings[-1], 2 * math.pi)) < 1e-9
        # on arcs each chord points half-way between the tangents at its ends; on lines along them
        step = np.diff(lane.points, axis=0)
        chord = np.arctan2(step[:, 1], step[:, 0])
        middle = lane.headings[:-1] + 0.5 * wrap_angle(np.diff(lane.headings))
        assert np.abs(wrap_angle(chord - middle)).max() < 1e-6
    assert len(network.buildings) > 0 and len(network.kerbs) > 0


def test_every_random_draw_comes_from_np_random():
    a = DrivingEnv(town="random", observations=("state",))
    b = DrivingEnv(town="random", observations=("state",))
    a.reset(seed=11)
    np.random.seed(0)
    b.reset(seed=11)  # the global numpy state must not matter
    np.testing.assert_array_equal(a._simulation.network.nodes, b._simulation.network.nodes)
    np.testing.assert_array_equal(a._simulation.traffic.poses, b._simulation.traffic.poses)


@pytest.mark.parametrize("where", ["own lane", "next lane", "after the next connector"])
def test_traffic_sees_what_is_ahead_along_its_path(where):
    """A car's leader gap, bumper to bumper, to a car parked ahead on its own lane, on the
    connector right after it, or on the road the next connector leads to."""
    from sb3_cv_rl.envs.driving import vehicles
    from sb3_cv_rl.envs.driving.road import grid_town

    network = grid_town()
    lane = next(int(road) for road in network.road_lanes if network.lanes[int(road)].successors)
    connector = network.lanes[lane].successors[0]
    exit_lane = network.connector_exits[connector]
    length, connector_length = network.lanes[lane].length, network.lanes[connector].length
    traffic = vehicles.Traffic(network, 1, mean_speed=8.0)
    traffic.spawn(np.random.default_rng(0), [])
    traffic.lane[0], traffic.s[0], traffic.next_lane[0] = lane, length - 10.0, connector
    parked_lane, parked_s, expected = {
        "own lane": (lane, length - 4.0, 6.0),
        "next lane": (connector, 3.0, 10.0 + 3.0),
        "after the next connector": (exit_lane, 3.0, 10.0 + connector_length + 3.0),
    }[where]
    parked = (np.array([parked_lane]), np.array([parked_s]), np.array([0.0]), np.array([CAR_LENGTH]))
    ahead = traffic._leaders(traffic.lane.tolist(), traffic.s.tolist(), traffic.speed.tolist(),
                             traffic.next_lane.tolist(), parked)
    assert ahead.gap[0] == pytest.approx(expected - CAR_LENGTH)
    assert ahead.leader_speed[0] == 0.0
    assert ahead.first_in_lane[0]  # an obstacle, not a car, ahead on its lane
