"""The live policy's decisions: the training observation rebuilt from a wire scan, every hold rule, and the
node switching between the models it holds when the service selects one."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
import torch
from helpers import shipped_model, wait_until

from agent.live import LivePolicy, observed_ranges, state_vector
from agent.live_node import AgentNode
from agent.model_file import action_spec, load_model, observation_spec, save_model
from agent.networks import PAPER_NETWORK, build_q_network
from domain.task import TaskConfig
from domain.world import load_world
from sim import kinematics, lidar
from sim.lidar import LidarModel
from sim.vec_env import BatchedNavEnv
from wire import codecs, keys
from wire.session import open_session
from wire.subscriber import decode_json, subscribe

torch.set_num_threads(1)


def constant_action_model(path, action: int):
    net = build_q_network(PAPER_NETWORK)
    with torch.no_grad():
        net[-1].weight.zero_()
        net[-1].bias.copy_(torch.nn.functional.one_hot(torch.tensor(action), 5).float())
    meta = {"algorithm": "ddqn", "world": "stage1", "observation": observation_spec(),
            "actions": action_spec(TaskConfig.paper()), "network": PAPER_NETWORK.to_dict(), "task": "paper",
            "training": {"command": "hand-built", "seed": 0}, "arena_version": "0.1.0"}
    save_model(path, net, meta)
    return load_model(path)


def wire_scan(world, pose, t: float = 0.0) -> codecs.Scan:
    """A noiseless 360-beam scan at ``pose`` through the CDR codec, as the robot would send it."""
    ranges = lidar.scan(world, np.asarray(pose, dtype=float))
    return codecs.decode_scan(codecs.encode_scan(ranges, t))


@pytest.mark.parametrize("pose, goal", [((0.3, -0.2, 0.7), (-1.5, 1.5)), ((-0.9, 0.1, -2.8), (1.2, -1.4))])
def test_live_state_equals_the_training_observation(pose, goal):
    world = load_world("stage2")
    env = BatchedNavEnv(world, n_envs=1, lidar=LidarModel(noise_sigma=0.0))
    expected = env.reset_to(0, pose, goal)
    live = state_vector(wire_scan(world, pose), pose, goal)
    assert live.shape == (1, 26) and live.dtype == np.float32
    np.testing.assert_allclose(live[0], expected, atol=1e-5)


def test_beams_are_picked_by_angle_and_no_returns_read_max_range():
    ranges = np.arange(720, dtype=np.float32) / 1000  # a 0.5 degree scanner starting at -90 degrees
    ranges[210] = np.inf  # index 210 is 15 degrees: no return
    scan = codecs.Scan(ranges, angle_min=-math.pi / 2, angle_increment=math.radians(0.5), range_min=0.12,
                       range_max=3.5, t=0.0)
    picked = observed_ranges(scan)
    assert picked[0] == pytest.approx(0.180)  # 0 degrees is index 180
    assert picked[1] == pytest.approx(3.5)    # 15 degrees: the inf beam
    assert picked[2] == pytest.approx(0.240)  # 30 degrees is index 240


def test_a_scan_without_beam_spacing_is_dropped(tmp_path):
    policy = LivePolicy(constant_action_model(tmp_path / "m.pt", 2), TaskConfig.paper(), clock=Clock())
    policy.on_scan(codecs.Scan(np.ones(360, np.float32), 0.0, 0.0, 0.12, 3.5, 0.0))
    assert policy.scan is None and policy.rejected_scans == 1


@pytest.mark.parametrize("range_min, range_max", [(0.12, 0.0), (0.12, 0.12), (-0.1, 3.5), (0.12, math.nan),
                                                  (math.inf, 3.5)])
def test_a_scan_with_unusable_range_limits_is_dropped(tmp_path, range_min, range_max):
    """Every reading of such a scan would count as no return, i.e. free space all round: never drive on it."""
    policy = LivePolicy(constant_action_model(tmp_path / "m.pt", 2), TaskConfig.paper(), clock=Clock())
    policy.on_scan(codecs.Scan(np.ones(360, np.float32), 0.0, math.radians(1), range_min, range_max, 0.0))
    assert policy.scan is None and policy.rejected_scans == 1


# --- scans as real drivers publish them ------------------------------------------------------------------
# From (-1.2, -1.3) in stage1 the beams towards the far corner see more than 3.5 m, and those along the near
# walls about 0.5 m: a scan with both kinds of reading.
DRIVER_POSE = (-1.2, -1.3, 0.4)


def true_distances(n: int, angle_min: float, inc: float) -> np.ndarray:
    """Exact distances (n,) from DRIVER_POSE in stage1 along beam i at angle_min + i * inc (robot frame)."""
    world = load_world("stage1")
    x, y, yaw = DRIVER_POSE
    offsets = angle_min + np.arange(n) * inc
    return world.obstacles.cast(np.array([[x, y]]), np.array([yaw]), offsets)[0].astype(np.float32)


def clean_scan() -> codecs.Scan:
    """The simulator's ideal scan, through the codec: 360 beams from 0 deg, +1 deg, no return = 3.5 m."""
    d = true_distances(360, 0.0, math.radians(1))
    return codecs.decode_scan(codecs.encode_scan(np.minimum(d, 3.5), 0.0))


def driver_scan(n: int, angle_min: float, inc: float, no_return: float, range_min: float = 0.12,
                range_max: float = 3.5) -> codecs.Scan:
    """A scan shaped like a real driver's: beams past range_max or under range_min read ``no_return``."""
    d = true_distances(n, angle_min, inc)
    ranges = np.where((d >= range_min) & (d <= range_max), d, np.float32(no_return)).astype(np.float32)
    return codecs.decode_scan(codecs.encode_scan(ranges, 0.0, angle_min=angle_min, angle_increment=inc,
                                                 range_min=range_min, range_max=range_max))


DEG = math.radians(1)


@pytest.mark.parametrize("n, angle_min, inc", [
    (360, 0.0, DEG),                # hls_lfcd_lds_driver (LDS-01)
    (360, 0.0, -DEG),               # chronological_order: the same sweep published in -1 deg steps
    (360, -math.pi, DEG),           # a -180..180 deg scanner
    (360, math.pi, -DEG),
    (720, 0.0, DEG / 2),            # 0.5 deg resolution
    (720, -math.pi, DEG / 2),
    (720, 0.0, -DEG / 2),
], ids=lambda v: f"{v:.4f}" if isinstance(v, float) else str(v))
@pytest.mark.parametrize("no_return", [0.0, math.inf, math.nan], ids=["zero", "inf", "nan"])
def test_driver_shaped_scans_give_the_clean_scans_ranges(n, angle_min, inc, no_return):
    scan = driver_scan(n, angle_min, inc, no_return)
    blank = scan.ranges == 0.0 if no_return == 0.0 else ~np.isfinite(scan.ranges)
    assert blank.sum() > n // 20, "the pose must give beams without a return"
    expected = observed_ranges(clean_scan())
    assert (expected == 3.5).sum() >= 2 and expected.min() < 1.0
    np.testing.assert_allclose(observed_ranges(scan), expected, atol=1e-5)


def test_a_zero_reading_is_free_space_not_an_obstacle_touching_the_robot():
    ranges = np.full(360, 2.0, dtype=np.float32)
    ranges[:30] = 0.0  # the LDS-01 driver's "no return" on the beams straight ahead
    scan = codecs.decode_scan(codecs.encode_scan(ranges, 0.0))
    picked = observed_ranges(scan)
    assert picked[0] == 3.5 and picked[1] == 3.5 and picked[2] == 2.0


def test_readings_outside_the_scans_own_limits_are_no_returns():
    ranges = np.full(360, 2.0, dtype=np.float32)
    ranges[0], ranges[15] = 0.10, 3.2  # under range_min 0.15; over range_max 3.0
    scan = codecs.decode_scan(codecs.encode_scan(ranges, 0.0, range_min=0.15, range_max=3.0))
    assert observed_ranges(scan)[:3].tolist() == [3.5, 3.5, 2.0]


# --- the live agent on LDS-01-shaped scans, closed loop ---------------------------------------------------
ROLLOUT_DT = 0.2  # s per decision, as in training
SUBSTEPS = 20     # clearance checked every 0.01 s of the motion


@pytest.mark.parametrize("actuation", ["ideal", "realistic"])
@pytest.mark.parametrize("goal_index", range(4))
def test_live_agent_on_lds01_scans_drives_to_each_stage1_goal(goal_index, actuation):
    """The shipped ddqn_stage1 as the live agent (LivePolicy.decide), fed realistic LDS-01 scans (0.0 on every
    beam past 3.5 m or under 0.12 m, distance-dependent noise, dropouts, rear mount, 0.2 s sweep) through the
    codec, reaches each evaluation goal of stage1 from the spawn within 500 steps without touching anything.
    ``realistic`` also shapes the commands as the Burger does (Realism.realistic: firmware clamp, acceleration
    limit, motor noise, 0.05 s latency)."""
    model = load_model(shipped_model("ddqn_stage1"))
    world, task = load_world("stage1"), TaskConfig.paper()
    scanner = LidarModel.realistic("lds01")
    realism = kinematics.Realism.realistic() if actuation == "realistic" else kinematics.Realism()
    drive = kinematics.Drive(1, realism, dt=ROLLOUT_DT)
    rng = np.random.default_rng([7, goal_index])
    goal = world.evaluation_goals[goal_index]
    policy = LivePolicy(model, task, clock=Clock())
    assert policy.on_goal(codecs.Pose2DStamped(goal[0], goal[1], 0.0, 0.0, frame_id="map"))
    pose = np.array([world.spawn.x, world.spawn.y, world.spawn.yaw])
    applied = (0.0, 0.0)
    zeros, lowest = 0, math.inf
    for step in range(task.max_steps):
        ranges = lidar.scan(world, pose, rng, scanner, velocity=applied)
        zeros += int((ranges == 0.0).sum())
        policy.on_scan(codecs.decode_scan(codecs.encode_scan(ranges, step * ROLLOUT_DT, range_min=scanner.range_min,
                                                             range_max=scanner.range_max)))
        policy.on_pose(*pose)
        decision = policy.decide()
        if decision.reason == "goal reached":
            break
        assert decision.state == "driving", decision
        noise = rng.standard_normal((1, drive.noise_channels)) if drive.noise_channels else None
        v, w = (float(a[0]) for a in drive.apply(np.array([decision.linear]), np.array([decision.angular]), noise))
        # the previous command stays in force for the latency, then this one (as the virtual robot does)
        for (sv, sw), span in ((applied, realism.latency), ((v, w), ROLLOUT_DT - realism.latency)):
            n = max(1, round(SUBSTEPS * span / ROLLOUT_DT))
            for _ in range(n if span > 0 else 0):
                pose = kinematics.integrate(pose, sv, sw, span / n)
                lowest = min(lowest, float(world.obstacles.clearance(pose[None, :2])[0]))
                assert world.bounds.contains(pose[0], pose[1]), f"left the arena at step {step}: {pose}"
        assert lowest > kinematics.ROBOT_RADIUS, f"collision at step {step}: clearance {lowest:.3f} m at {pose}"
        applied = (v, w)
    else:
        raise AssertionError(f"goal {goal} not reached in {task.max_steps} steps; ended at {pose}")
    assert math.dist(pose[:2], goal) < task.goal_radius
    assert zeros > 100, "the scans must have carried the LDS-01's 0.0 readings"


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_holds_until_every_input_is_fresh_then_drives(tmp_path):
    world = load_world("stage1")
    clock = Clock()
    policy = LivePolicy(constant_action_model(tmp_path / "m.pt", 3), TaskConfig.paper(), max_age=0.5, clock=clock)
    assert policy.decide().reason == "no goal"
    assert not policy.on_goal(codecs.Pose2DStamped(1.0, 1.0, 0.0, 0.0, frame_id=""))
    assert not policy.on_goal(codecs.Pose2DStamped(float("nan"), 1.0, 0.0, 0.0, frame_id="map"))
    assert policy.rejected_goals == 2 and policy.decide().reason == "no goal"
    assert policy.on_goal(codecs.Pose2DStamped(1.0, 1.0, 0.0, 0.0, frame_id="map"))
    assert policy.decide().reason == "no scan"
    policy.on_scan(wire_scan(world, (0, 0, 0)))
    assert policy.decide().reason == "no pose"
    policy.on_pose(0.0, 0.0, 0.0)
    d = policy.decide()
    assert (d.state, d.action, d.linear, d.angular) == ("driving", 3, 0.15, 0.75)
    assert d.distance == pytest.approx(math.sqrt(2))

    clock.t += 0.6
    policy.on_pose(0.0, 0.0, 0.0)
    assert policy.decide().reason == "scan stale"
    policy.on_scan(wire_scan(world, (0, 0, 0)))
    clock.t += 0.6
    policy.on_scan(wire_scan(world, (0, 0, 0)))
    d = policy.decide()
    assert d.reason == "pose stale" and (d.linear, d.angular) == (0.0, 0.0)


def test_the_pose_goes_stale_sooner_than_the_scan_and_the_watchdog_is_told(tmp_path):
    """Poses come at the camera's 30 Hz, scans at 5 Hz: a stalled tracker must stop the robot sooner than a
    scan's age could tell; stale() is what makes the agent's watchdog decide between scans."""
    world = load_world("stage1")
    clock = Clock()
    policy = LivePolicy(constant_action_model(tmp_path / "m.pt", 3), TaskConfig.paper(), max_age=0.5, clock=clock,
                        pose_max_age=0.3)
    policy.on_goal(codecs.Pose2DStamped(1.0, 1.0, 0.0, 0.0, frame_id="map"))
    policy.on_scan(wire_scan(world, (0, 0, 0)))
    policy.on_pose(0.0, 0.0, 0.0)
    assert policy.decide().state == "driving" and not policy.stale()
    clock.t += 0.25
    assert policy.decide().state == "driving" and not policy.stale()
    clock.t += 0.1
    assert policy.stale() and policy.decide().reason == "pose stale"
    assert policy.pose_now() == (None, "pose stale")


def test_tracker_lost_and_goal_reached_hold_the_robot(tmp_path):
    world = load_world("stage1")
    policy = LivePolicy(constant_action_model(tmp_path / "m.pt", 2), TaskConfig.paper(), clock=Clock())
    policy.on_goal(codecs.Pose2DStamped(1.0, 0.0, 0.0, 0.0, frame_id="map"))
    policy.on_scan(wire_scan(world, (0, 0, 0)))
    policy.on_pose(0.0, 0.0, 0.0)
    policy.on_tracker_status({"state": "lost"})
    assert policy.decide().reason == "tracker lost"
    policy.on_tracker_status({"state": "tracking"})
    assert policy.decide().state == "driving"
    policy.on_tracker_status(["not", "a", "status"])  # ignored, not fatal
    policy.on_pose(0.8, 0.0, 0.0)  # 0.2 m from the goal: arrived
    assert policy.decide().reason == "goal reached"
    policy.on_pose(0.0, 0.0, 0.0)  # pushed away again: still done with this goal
    assert policy.decide().reason == "goal reached"
    policy.on_goal(codecs.Pose2DStamped(-1.0, 0.0, 0.0, 0.0, frame_id="map"))
    assert policy.decide().state == "driving"


def test_odom_pose_source_ignores_the_tracker(tmp_path):
    world = load_world("stage1")
    policy = LivePolicy(constant_action_model(tmp_path / "m.pt", 2), TaskConfig.paper(), use_tracker=False, clock=Clock())
    policy.on_goal(codecs.Pose2DStamped(1.0, 0.0, 0.0, 0.0, frame_id="odom"))
    policy.on_scan(wire_scan(world, (0, 0, 0)))
    policy.on_pose(0.0, 0.0, 0.0)
    policy.on_tracker_status({"state": "lost"})
    assert policy.decide().state == "driving"


def test_stop_command_drops_the_goal_until_the_next_one(tmp_path):
    world = load_world("stage1")
    policy = LivePolicy(constant_action_model(tmp_path / "m.pt", 2), TaskConfig.paper(), clock=Clock())
    policy.on_goal(codecs.Pose2DStamped(1.0, 0.0, 0.0, 0.0, frame_id="map"))
    policy.on_scan(wire_scan(world, (0, 0, 0)))
    policy.on_pose(0.0, 0.0, 0.0)
    assert policy.decide().state == "driving"
    assert not policy.on_control({"command": "dance"}) and not policy.on_control("stop")
    assert policy.decide().state == "driving", "unknown commands change nothing"
    assert policy.on_control({"command": "stop"})
    held = policy.decide()
    assert (held.state, held.reason, held.linear, held.angular) == ("holding", "no goal", 0.0, 0.0)
    policy.on_goal(codecs.Pose2DStamped(-1.0, 0.0, 0.0, 0.0, frame_id="map"))
    assert policy.decide().state == "driving"


def test_an_agent_holding_two_models_switches_on_selection_and_says_which_drives(zenoh_ports, tmp_path):
    world = load_world("stage1")
    turn_left, turn_right = constant_action_model(tmp_path / "left.pt", 4), constant_action_model(tmp_path / "right.pt", 0)
    policy = LivePolicy(turn_left, TaskConfig.paper(), use_tracker=False)
    node_session, session = open_session(), open_session()
    node = AgentNode(node_session, policy, "tb3_1", "odom", {"left": turn_left, "right": turn_right})

    def select(name) -> dict:
        replies = list(session.get(keys.agent_select("tb3_1"), payload=json.dumps({"model": name}), timeout=5.0))
        return json.loads(replies[0].ok.payload.to_bytes())

    def drive() -> int:
        policy.on_goal(codecs.Pose2DStamped(1.0, 0.0, 0.0, 0.0, frame_id="map"))
        policy.on_scan(wire_scan(world, (0, 0, 0)))
        policy.on_pose(0.0, 0.0, 0.0)
        return policy.decide().action

    try:
        assert (node.active, drive()) == ("left", 4)
        answer = wait_until(lambda: select("right"), 10, "the agent's answer")
        assert answer == {"ok": True, "model": "right", "hash": turn_right.hash, "algorithm": "ddqn",
                          "source": turn_right.source}
        assert turn_right.hash.startswith("sha256:") and turn_right.hash != turn_left.hash
        assert policy.goal is None and policy.decide().reason == "no goal"  # the old goal is not driven on
        assert drive() == 0  # the selected model decides now
        status = node.status()
        assert (status["model_name"], status["model_hash"], status["models"], status["model"]) == \
            ("right", turn_right.hash, ["left", "right"], turn_right.source)
        refused = select("ddqn_stage9")
        assert refused["ok"] is False and "holds no model 'ddqn_stage9'" in refused["error"]
        assert refused["models"] == ["left", "right"] and node.active == "right"
        assert select(None)["ok"] is False  # no name: refused, not a crash
    finally:
        node.stop()
        session.close()
        node_session.close()


def test_after_a_stall_the_goal_is_dropped_even_with_fresh_looking_inputs_until_a_new_goal(tmp_path):
    """A SIGCONTed agent finds scans and poses that arrived just now (queued while it slept): it must not
    drive on them to the old goal."""
    world = load_world("stage1")
    policy = LivePolicy(constant_action_model(tmp_path / "m.pt", 2), TaskConfig.paper(), clock=Clock())
    policy.on_goal(codecs.Pose2DStamped(1.0, 0.0, 0.0, 0.0, frame_id="map"))
    policy.on_stall(3.0)
    policy.on_scan(wire_scan(world, (0, 0, 0)))
    policy.on_pose(0.0, 0.0, 0.0)
    held = policy.decide()
    assert (held.state, held.reason, held.linear, held.angular) == ("holding", "stalled", 0.0, 0.0)
    policy.on_goal(codecs.Pose2DStamped(1.0, 0.0, 0.0, 0.0, frame_id="map"))  # the service sends it again
    assert policy.decide().state == "driving"


def test_every_command_is_followed_by_its_decision_naming_the_pose_and_scan_it_was_decided_on(zenoh_ports, tmp_path):
    """``arena/NS/agent/decision``: what the benchmark's pose and scan ages are computed from."""
    world = load_world("stage1")
    policy = LivePolicy(constant_action_model(tmp_path / "m.pt", 3), TaskConfig.paper())
    node_session, session = open_session(), open_session()
    node = AgentNode(node_session, policy, "tb3_1", "tracker")
    heard: list[tuple[str, object]] = []
    subscribe(session, keys.agent_decision("tb3_1"), decode_json, lambda _k, d: heard.append(("decision", d)))
    subscribe(session, keys.cmd_vel("tb3_1"), codecs.decode_twist, lambda _k, t: heard.append(("cmd_vel", t)))
    goal, pose, scan = (session.declare_publisher(k) for k in (keys.goal_pose("tb3_1"), keys.tracked_pose("tb3_1"),
                                                                 keys.scan("tb3_1")))
    ranges = lidar.scan(world, np.zeros(3))

    def decided(pose_stamp: float, scan_stamp: float):
        return next((d for kind, d in list(heard) if kind == "decision" and d["trigger"] == "scan"
                     and (d["pose_stamp"], d["scan_stamp"]) == (pose_stamp, scan_stamp)), None)

    try:
        def first():  # until the sessions have met
            goal.put(codecs.encode_pose_stamped(1.0, 1.0, 0.0, 0.0, "map"))
            pose.put(codecs.encode_pose_stamped(0.0, 0.0, 0.0, 1000.25, "map"))
            scan.put(codecs.encode_scan(ranges, 1000.5))
            time.sleep(0.1)
            return decided(1000.25, 1000.5)

        assert wait_until(first, 15, "a decision on the first pose and scan")["state"] == "driving"
        pose.put(codecs.encode_pose_stamped(0.01, 0.0, 0.0, 1000.75, "map"))
        wait_until(lambda: policy.pose is not None and policy.pose[2] == 1000.75, 5, "the newer pose")
        before = time.time()
        scan.put(codecs.encode_scan(ranges, 1001.0))
        d = wait_until(lambda: decided(1000.75, 1001.0), 5, "a decision on the newer pose and scan")
        assert before <= d["t"] <= time.time() and 0 <= d["latency_ms"] < 1000
        assert (d["state"], d["reason"], d["linear"], d["angular"]) == ("driving", "", 0.15, 0.75)
    finally:
        node.stop()
        time.sleep(0.3)
        session.close()
        node_session.close()
    kinds = [kind for kind, _ in heard]
    assert kinds == ["cmd_vel", "decision"] * (len(kinds) // 2), "each cmd_vel is followed by its decision"
    twists = [(d["linear"], d["angular"]) for kind, d in heard if kind == "decision"]
    assert twists == [t for kind, t in heard if kind == "cmd_vel"], "a decision says what its cmd_vel carried"
    last = heard[-1][1]
    assert (last["trigger"], last["state"], last["linear"], last["angular"]) == ("shutdown", "holding", 0.0, 0.0)
