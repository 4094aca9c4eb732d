"""N copies of the navigation task stepped at once, with auto-reset (the trainer's simulator).

Every copy owns three random streams, seeded from ``seed + i``: episodes (start jitter, the first
observation's noise), training goals, and per-step noise (lidar, motors); goals and step noise are drawn
in blocks. A copy's draws therefore never depend on the batch it runs in: copy i of an env seeded ``s``
behaves exactly like a one-copy env seeded ``s + i``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from domain.scan import OBS_RANGE_MAX, OBSERVED_BEAMS, REDUCTIONS, beam_indices, observation_ranges, valid_returns
from domain.task import OBS_SIZE, TaskConfig, in_bounds, judge, observe
from domain.world import World, load_world
from sim import step_kernel
from sim.goals import MIN_GOAL_DISTANCE, GoalSampler
from sim.kinematics import Drive, Realism, integrate
from sim.lidar import LDS01, LidarModel, sense, sweep_poses


@dataclass(frozen=True)
class Randomisation:
    """Per-episode ranges (uniform) that each copy's sensor and actuation are drawn from, around the
    realistic models (domain randomisation, the ``general`` training preset)."""

    latency: tuple[float, float] = (0.0, 0.2)  # s, command latency
    range_noise: tuple[float, float] = (0.5, 2.0)  # x the lidar model's range noise
    dropout: tuple[float, float] = (0.0, 0.10)  # base dropout probability per beam
    motor_noise: tuple[float, float] = (0.5, 2.0)  # x the motor noise

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        """One episode's (latency, range noise scale, dropout, motor noise scale)."""
        low, high = zip(self.latency, self.range_noise, self.dropout, self.motor_noise)
        return rng.uniform(low, high)


START_CLEARANCE = 0.2  # m: jittered evaluation starts keep this clearance (a collision is judged under 0.12 m)


class BatchedNavEnv:
    """``reset() -> obs (N, 26)``; ``step(actions (N,)) -> obs, reward, terminated, truncated, info``.
    ``compiled``: step with :mod:`sim.step_kernel` where it applies (the same results, several times faster
    at few copies); False steps in numpy, the reference the kernel is tested against."""

    def __init__(
        self,
        world: World | str,
        n_envs: int = 1,
        task: TaskConfig | None = None,
        seed: int = 0,
        realism: Realism | None = None,
        eval_mode: bool = False,
        jitter: tuple[float, float] = (0.05, 0.1),
        lidar: LidarModel = LDS01,
        randomisation: Randomisation | None = None,
        random_starts: bool = False,
        observation: str = "beam",
        compiled: bool = True,
    ):
        if not (isinstance(n_envs, (int, np.integer)) and n_envs >= 1):
            raise ValueError(f"n_envs must be a positive int, got {n_envs!r}")
        if len(jitter) != 2 or min(jitter) < 0:
            raise ValueError(f"jitter must be (position m, yaw rad) >= 0, got {jitter!r}")
        self.world = load_world(world)
        self.n_envs = int(n_envs)
        self.task = task or TaskConfig.paper()
        self.realism = realism or Realism()
        self.lidar = lidar
        self.eval_mode = eval_mode
        self.jitter = (float(jitter[0]), float(jitter[1]))
        self._obstacles = self.world.obstacles
        if observation not in REDUCTIONS:
            raise ValueError(f"unknown observation {observation!r}: expected one of {', '.join(REDUCTIONS)}")
        self.observation = observation
        self._offsets = LDS01.offsets(OBSERVED_BEAMS)  # the observation's beams are fixed by design
        # sector_min: five rays 3 deg apart across each 15 deg sector (a regular 120-ray scan from -6 deg)
        self._spread = np.radians([-6.0, -3.0, 0.0, 3.0, 6.0]) if observation == "sector_min" else None
        spread = np.zeros(1) if self._spread is None else self._spread
        self._rays = (self._offsets[:, None] + spread[None, :]).reshape(-1)  # every cast ray's angle, in order
        self._lags = lidar.beam_lags(OBSERVED_BEAMS)
        self._angular = np.asarray(self.task.actions)
        self._forward = np.full(self.n_envs, self.task.linear_speed)  # every step's commanded v
        self.random_starts = random_starts
        self._sampler = GoalSampler(self.world, min_start_distance=0.0 if random_starts else MIN_GOAL_DISTANCE)
        self._drive = Drive(self.n_envs, self.realism, self.task.dt)
        self._lidar_width = len(self._rays) * lidar.noise_channels  # normals per copy for one observation's ranges
        self.randomisation = randomisation
        # per copy: (latency s, range noise scale, dropout, motor noise scale), redrawn per episode when randomised
        self._params = np.tile([self.realism.latency, 1.0, lidar.dropout, 1.0], (self.n_envs, 1))
        self._velocity = np.zeros((self.n_envs, 2))  # applied (v, w) of the last step (for latency)
        self._poses = np.zeros((self.n_envs, 3))
        self._goals = np.zeros((self.n_envs, 2))
        self._steps = np.zeros(self.n_envs, dtype=np.int64)
        self._pinned_goals: np.ndarray | None = None
        self._jittered = eval_mode and max(self.jitter) > 0
        s = self.world.spawn
        self._spawn_distances = step_kernel.cast(self._obstacles, [[s.x, s.y]], [s.yaw], self._rays)[0]
        self._compiled = self._compiled_step() if compiled else None
        self.seed(seed)

    def _compiled_step(self) -> _CompiledStep | None:
        """This env's step by :mod:`sim.step_kernel` where it computes what :meth:`_step_numpy` does: the
        ideal lidar without dropouts (the paper's simulator), the ``beam`` observation, no latency and no
        randomisation; else None."""
        lidar = self.lidar
        if not (lidar.is_ideal and lidar.dropout == 0 and self.randomisation is None and self.observation == "beam"
                and self.realism.latency == 0):
            return None
        return _CompiledStep(self)

    # ----- seeding and episodes

    def seed(self, seed: int) -> None:
        """Re-create every copy's random streams (copy i from ``seed + i``); the next reset starts over."""
        if not (isinstance(seed, (int, np.integer)) and seed >= 0):
            raise ValueError(f"seed must be an int >= 0, got {seed!r}")
        self._seed = int(seed)
        streams = [np.random.SeedSequence(self._seed + i).spawn(3) for i in range(self.n_envs)]
        self._episode_rngs = [np.random.default_rng(s[0]) for s in streams]
        self._goal_streams = [self._sampler.stream(np.random.default_rng(s[1])) for s in streams]
        width = self._lidar_width + self._drive.noise_channels
        self._step_noise = _BlockNoise([np.random.default_rng(s[2]) for s in streams], width)
        self._episodes = np.zeros(self.n_envs, dtype=np.int64)

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Start a new episode in every copy (reseeding first when ``seed`` is given); obs (N, 26)."""
        if seed is not None:
            self.seed(seed)
        return self._start_episodes(np.arange(self.n_envs))

    def reset_to(self, i: int, pose, goal) -> np.ndarray:
        """Start a new episode in copy ``i`` at ``pose`` (x, y, yaw) aiming at ``goal`` (x, y), for
        evaluation; returns its first observation (26,). Later episodes follow the usual rules."""
        if not 0 <= int(i) < self.n_envs:
            raise IndexError(f"copy {i} out of range for {self.n_envs} copies")
        pose, goal = _finite(pose, 3, "pose"), _finite(goal, 2, "goal")
        self._check_in_bounds(pose[None], "pose")
        self._check_in_bounds(goal[None], "goal")
        return self._start_episodes(np.array([int(i)]), pose[None], goal[None])[0]

    def set_goals(self, goals) -> None:
        """Pin copy i's goal to ``goals[i]`` (N, 2), now and for its following episodes; None unpins
        (goals are drawn again from the next episode on)."""
        if goals is None:
            self._pinned_goals = None
            return
        goals = _finite(goals, 2, "goals", rows=self.n_envs)
        self._check_in_bounds(goals, "goals")
        self._pinned_goals = goals.copy()
        self._goals[:] = goals

    def _check_in_bounds(self, points: np.ndarray, name: str) -> None:
        outside = np.flatnonzero(~in_bounds(self.world, points))
        if len(outside):
            where = tuple(points[outside[0], :2])
            raise ValueError(f"{name} {where} lies outside the bounds of world {self.world.name!r}")

    def _start_episodes(self, rows: np.ndarray, poses=None, goals=None) -> np.ndarray:
        """Begin episodes in copies ``rows``; returns their first observations."""
        n = len(rows)
        starts, targets = np.empty((n, 3)), np.empty((n, 2))
        noise = np.empty((n, self._lidar_width), dtype=np.float32)
        for j, i in enumerate(rows):
            rng = self._episode_rngs[i]
            starts[j] = self._start_pose(rng, i) if poses is None else poses[j]
            targets[j] = self._next_goal(i, starts[j]) if goals is None else goals[j]
            if self._lidar_width:
                noise[j] = rng.standard_normal(self._lidar_width, dtype=np.float32)
            if self.randomisation is not None:
                self._params[i] = self.randomisation.draw(rng)
        self._poses[rows], self._goals[rows] = starts, targets
        self._episodes[rows] += 1
        self._steps[rows] = 0
        self._velocity[rows] = 0.0
        self._drive.stop(rows)
        if self.lidar.is_ideal:
            if poses is None and not self._jittered and not self.random_starts:  # every start is the spawn
                distances = np.broadcast_to(self._spawn_distances, (n, len(self._rays)))
            else:
                distances = step_kernel.cast(self._obstacles, starts[:, :2], starts[:, 2], self._rays)
            if self._compiled is not None:
                return self._compiled.observe_starts(distances, noise, starts, targets)
            published = self.lidar.measure(distances, self._lidar_noise(noise, rows))
        else:  # at rest: every beam from the start pose
            published = sense(self._obstacles, starts, self.lidar, OBSERVED_BEAMS, self._lidar_noise(noise, rows),
                              self._dropout(rows), self._spread)
        return observe(self._observed(published), starts, targets)

    def _lidar_noise(self, flat: np.ndarray, rows) -> np.ndarray | None:
        """Per-ray normals (n, rays, channels), range noise scaled per copy; None without lidar noise."""
        if not self._lidar_width:
            return None
        noise = flat.reshape(len(flat), len(self._rays), self.lidar.noise_channels)
        if self.randomisation is not None and self.lidar.has_range_noise:
            noise = noise.copy()
            noise[..., 0] *= self._params[rows, 1, None].astype(np.float32)
        return noise

    def _dropout(self, rows) -> np.ndarray | None:
        return None if self.randomisation is None else self._params[rows, 2, None]

    def _observed(self, published: np.ndarray) -> np.ndarray:
        """The policy's ranges from the published rays (domain.scan, as the live agent does)."""
        lidar, rays = self.lidar, self._rays
        return observation_ranges(published, float(rays[0]), float(rays[1] - rays[0]), lidar.range_min,
                                  lidar.range_max, self.observation)

    def _nearest_return(self, published: np.ndarray) -> np.ndarray:
        """The smallest real return of each copy's beams (the ideal model's readings all count)."""
        if self.lidar.is_ideal:
            return published.min(axis=1)
        ok = valid_returns(published, self.lidar.range_min, self.lidar.range_max)
        return np.where(ok, published, np.inf).min(axis=1)

    def _start_pose(self, rng: np.random.Generator, i: int) -> np.ndarray:
        if self.random_starts:  # anywhere free, any heading
            x, y = next(self._goal_streams[i])
            return np.array([x, y, rng.uniform(-np.pi, np.pi)])
        s = self.world.spawn
        spawn = np.array([s.x, s.y, s.yaw])
        if not self.eval_mode:
            return spawn
        dp, dyaw = self.jitter
        for _ in range(100):  # a jittered start keeps the robot clear of obstacles and inside the arena
            pose = spawn + rng.uniform([-dp, -dp, -dyaw], [dp, dp, dyaw])
            if not self._jittered or (in_bounds(self.world, pose[None])[0]
                                      and self._obstacles.clearance(pose[None, :2])[0] >= START_CLEARANCE):
                return pose
        return spawn

    def _next_goal(self, i: int, start: np.ndarray) -> np.ndarray:
        """A pinned goal; else in evaluation the next evaluation goal, cycling from the copy's seed; else
        the copy's next training goal (at least MIN_GOAL_DISTANCE from a random start)."""
        if self._pinned_goals is not None:
            return self._pinned_goals[i]
        if not self.eval_mode:
            goal = next(self._goal_streams[i])
            while self.random_starts and np.hypot(*(goal - start[:2])) < MIN_GOAL_DISTANCE:
                goal = next(self._goal_streams[i])
            return goal
        goals = self.world.evaluation_goals
        return np.asarray(goals[(self._seed + i + self._episodes[i]) % len(goals)], dtype=float)

    # ----- stepping

    def step(self, actions):
        """Advance every copy one control step; copies whose episode ended start their next one.
        ``info``: ``final_obs`` (N, 26) the observations this step produced (before any auto-reset),
        ``outcome`` (N,) int8 (``RUNNING`` or an :attr:`domain.task.Outcome.code`), ``pose`` (N, 3) where the step
        left each robot."""
        angular = self._angular_speeds(actions)
        noise = self._step_noise.next()
        motor = noise[:, self._lidar_width :] if self.realism.motor_noise else None
        if motor is not None and self.randomisation is not None:
            motor = motor * self._params[:, 3, None].astype(np.float32)
        v, w = self._drive.apply(self._forward, angular, motor)
        if self._compiled is not None:
            obs, outcome, reward, terminated, truncated, ended = self._compiled(v, w, noise[:, : self._lidar_width])
        else:
            obs, outcome, reward, terminated, truncated = self._step_numpy(v, w, noise)
            ended = outcome.any()
        info = {"final_obs": obs.copy(), "outcome": outcome, "pose": self._poses.copy()}
        if ended:
            rows = np.flatnonzero(outcome)
            obs[rows] = self._start_episodes(rows)
        return obs, reward, terminated, truncated, info

    def _step_numpy(self, v: np.ndarray, w: np.ndarray, noise: np.ndarray):
        """Motion, sensing and judgement of a step in numpy (every model, every observation)."""
        latency = self._params[:, 0]
        if self.realism.latency or self.randomisation is not None:  # the previous command, then this one
            self._poses = integrate(self._poses, self._velocity[:, 0], self._velocity[:, 1], np.minimum(latency, self.task.dt))
            self._poses = integrate(self._poses, v, w, np.maximum(self.task.dt - latency, 0.0))
        else:
            self._poses = integrate(self._poses, v, w, self.task.dt)
        self._steps += 1
        poses = self._poses
        lidar_noise = self._lidar_noise(noise[:, : self._lidar_width], slice(None))
        if self.lidar.is_ideal:
            clear, distances = self._obstacles.sense(poses[:, :2], poses[:, 2], self._rays)
            published = self.lidar.measure(distances, lidar_noise)
        else:
            clear = self._obstacles.clearance(poses[:, :2])
            beam_poses = self._sweep(poses, v, w, latency) if self.lidar.sweep_time > 0 else poses
            published = sense(self._obstacles, beam_poses, self.lidar, OBSERVED_BEAMS, lidar_noise,
                              self._dropout(slice(None)), self._spread)
        self._velocity[:, 0], self._velocity[:, 1] = v, w
        obs = observe(self._observed(published), poses, self._goals)
        outcome, reward, terminated, truncated = judge(self.task, clear, obs, in_bounds(self.world, poses), self._steps,
                                                       self._nearest_return(published))
        return obs, outcome, reward, terminated, truncated

    def _sweep(self, poses: np.ndarray, v: np.ndarray, w: np.ndarray, latency: np.ndarray) -> np.ndarray:
        """Robot poses (N, 24, 3) at each observed beam's measurement time: back along this step's arc for
        the part of the sweep after the command took effect, then along the previous command's."""
        recent = np.maximum(self.task.dt - latency, 0.0)[:, None]  # s this step's command was in force
        lags = np.broadcast_to(self._lags, (self.n_envs, len(self._lags)))
        near = np.minimum(lags, recent)
        out = sweep_poses(poses, v, w, near)
        older = lags - near
        if older.any():
            out = sweep_poses(out, self._velocity[:, 0], self._velocity[:, 1], older)
        return out

    def _angular_speeds(self, actions) -> np.ndarray:
        """The commanded w (N,) of each copy's action, after checking the actions (one reduction: an action
        past the last fails the lookup)."""
        actions = np.asarray(actions)
        if actions.shape != (self.n_envs,) or actions.dtype.kind not in "iu":
            raise ValueError(f"expected {self.n_envs} integer actions, got shape {actions.shape} {actions.dtype}")
        if actions.dtype.kind == "u" or np.minimum.reduce(actions) >= 0:  # the ufunc: cheaper than .min()
            try:
                return self._angular[actions]
            except IndexError:
                pass
        raise ValueError(f"actions must lie in [0, {len(self._angular)}), got {actions.min()}..{actions.max()}")

    # ----- state, read-only copies

    @property
    def poses(self) -> np.ndarray:
        """Current poses (N, 3) x, y, yaw (after any auto-reset)."""
        return self._poses.copy()

    @property
    def goals(self) -> np.ndarray:
        """Current goals (N, 2)."""
        return self._goals.copy()

    @property
    def episode_steps(self) -> np.ndarray:
        """Steps taken in each copy's current episode (N,)."""
        return self._steps.copy()


class _CompiledStep:
    """A :class:`BatchedNavEnv`'s step by :func:`sim.step_kernel.step`, in place on its state, and its
    episodes' first observations by :func:`sim.step_kernel.observe_starts`."""

    def __init__(self, env: BatchedNavEnv):
        rays, lidar = env._rays, env.lidar
        self.env, self.n = env, env.n_envs
        self.geometry = (*step_kernel.geometry(env._obstacles), step_kernel.beam_table(rays))
        self.picks = beam_indices(len(rays), float(rays[0]), float(rays[1] - rays[0]))
        self.params = step_kernel.step_params(env.task, env.world, lidar.noise_sigma, lidar.range_min,
                                              lidar.range_max, OBS_RANGE_MAX)

    def __call__(self, v: np.ndarray, w: np.ndarray, noise: np.ndarray) -> tuple:
        """``(obs, outcome, reward, terminated, truncated, episodes ended)`` of a step with applied (v, w)
        and lidar noise (N, rays)."""
        env, n = self.env, self.n
        out = (np.empty((n, OBS_SIZE), np.float32), np.empty(n, np.int8), np.empty(n, np.float32),
               np.empty(n, np.bool_), np.empty(n, np.bool_))
        ended = step_kernel.step(env._poses, env._velocity, env._steps, v, w, noise, env._goals, *self.geometry,
                                 self.picks, self.params, *out)
        return (*out, ended)

    def observe_starts(self, distances: np.ndarray, noise: np.ndarray, poses: np.ndarray,
                       goals: np.ndarray) -> np.ndarray:
        obs = np.empty((len(poses), OBS_SIZE), np.float32)
        step_kernel.observe_starts(np.ascontiguousarray(distances), noise, poses, goals, self.picks, self.params, obs)
        return obs


class _BlockNoise:
    """Standard normals (N, width) per step, each copy's row drawn from its own stream in blocks of
    steps, so one Python call per copy serves many steps."""

    BLOCK = 64

    def __init__(self, rngs: list[np.random.Generator], width: int):
        self.rngs, self.width = rngs, width
        self.buffer = np.empty((len(rngs), self.BLOCK, width), dtype=np.float32)
        self.pos = self.BLOCK

    def next(self) -> np.ndarray:
        if not self.width:
            return self.buffer[:, 0]
        if self.pos == self.BLOCK:
            for rng, rows in zip(self.rngs, self.buffer):
                rng.standard_normal(rows.shape, dtype=np.float32, out=rows)
            self.pos = 0
        self.pos += 1
        return self.buffer[:, self.pos - 1]


def _finite(values, width: int, name: str, rows: int | None = None) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64)
    shape = (width,) if rows is None else (rows, width)
    if array.shape != shape or not np.isfinite(array).all():
        raise ValueError(f"{name} must be finite with shape {shape}, got {np.shape(values)}")
    return array
