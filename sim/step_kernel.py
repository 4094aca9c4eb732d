"""The simulator's hot paths compiled with numba: :func:`cast`, the ray casting of every simulated scan
(:func:`sim.lidar.sense`), :func:`step`, the paper's simulator step (motion, clearance, the observed beams,
the ideal lidar's noise, the observation and the task's judgement of every copy in one call), and
:func:`observe_starts`, the first observations of the episodes an auto-reset begins.

Why: at one copy, :meth:`sim.vec_env.BatchedNavEnv.step` in numpy is some eighty array calls of a few
microseconds each, whatever the work; these kernels do the same arithmetic in one call, so one copy steps
about fifteen times faster and 256 copies about twice as fast. They mirror, operation for operation and in
the same precision, :func:`sim.kinematics.integrate`, :meth:`domain.geometry.Obstacles.sense`,
:meth:`sim.lidar.LidarModel.measure` (the ideal model), :func:`domain.scan.observation_ranges` (``beam``),
:func:`domain.task.observe`, :func:`domain.task.in_bounds` and :func:`domain.task.judge`, so their results
are those of the numpy path bit for bit, as :func:`cast` gives :meth:`Obstacles.cast`'s numbers
(``tests/test_sim_step_kernel.py`` holds both to that). Those functions stay the definition; a change to
them is a change here.

Compiled once per machine (``cache=True``: the machine code is kept beside this file, or under
``NUMBA_CACHE_DIR``; :func:`warm_up`, which setup.sh runs, compiles every specialisation up front).
"""

from __future__ import annotations

import functools
import math
import weakref

import numba
import numpy as np

from domain.geometry import Obstacles
from domain.task import RUNNING, Outcome, TaskConfig
from domain.world import World, load_world

_TWO_PI = 2 * np.pi
_F32_INF = np.float32(np.inf)
# params: the step's scalars, one float64 array (one argument, so a call stays cheap)
(_DT, _SIGMA, _RANGE_MIN, _RANGE_MAX, _OBS_MAX, _COLLISION, _GOAL_RADIUS, _MAX_STEPS, _REWARD_GOAL,
 _REWARD_COLLISION, _XMIN, _XMAX, _YMIN, _YMAX) = range(14)
_SUCCESS, _COLLIDED, _TIMEOUT = Outcome.success.code, Outcome.collision.code, Outcome.timeout.code
_GEOMETRY: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def geometry(obstacles: Obstacles) -> tuple:
    """``(inner, every, circles, region)`` of ``obstacles`` as the kernels take them (made once per
    Obstacles): the region's edges and every edge as (S, 6) rows ``(start x, start y, edge x, edge y,
    squared length, 1 where a box begins)``, the circles (C, 3), and ``(xmin, xmax, ymin, ymax, 1)`` of
    the region (all zeros without one)."""
    tables = _GEOMETRY.get(obstacles)
    if tables is None:
        region = (*obstacles.region, 1.0) if obstacles.region is not None else (0.0,) * 5
        tables = (_edge_table(obstacles, True), _edge_table(obstacles, False),
                  np.ascontiguousarray(obstacles.circles), np.array(region))
        _GEOMETRY[obstacles] = tables
    return tables


def _edge_table(obstacles: Obstacles, inner: bool) -> np.ndarray:
    start, edge, len2, groups = obstacles.edge_arrays(inner)
    first = np.zeros(len(start))
    first[groups] = 1.0
    return np.column_stack([start, edge, len2.reshape(-1), first]) if len(start) else np.zeros((0, 6))


def beam_table(offsets: np.ndarray) -> np.ndarray:
    """(K, 2) float32 cos and sin of ray angles (K,) in the robot frame, rounded as Obstacles.cast does
    (read-only: a scan's few sets of angles are computed once)."""
    offsets = np.asarray(offsets, dtype=np.float64).reshape(-1)
    return _beam_table(offsets.tobytes())


@functools.lru_cache(maxsize=64)
def _beam_table(offsets: bytes) -> np.ndarray:
    angles = np.frombuffer(offsets, dtype=np.float64)
    table = np.column_stack([np.cos(angles).astype(np.float32), np.sin(angles).astype(np.float32)])
    table.setflags(write=False)
    return table


def step_params(task: TaskConfig, world: World, sigma: float, range_min: float, range_max: float,
                obs_max: float) -> np.ndarray:
    """The kernel's scalars for one env (see the ``_DT``... indices)."""
    b = world.bounds
    return np.array([task.dt, sigma, range_min, range_max, obs_max, task.collision_distance, task.goal_radius,
                     task.max_steps, task.reward_goal, task.reward_collision, b.xmin, b.xmax, b.ymin, b.ymax])


def cast(obstacles: Obstacles, origins: np.ndarray, yaws: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """:meth:`Obstacles.cast` compiled: distances (N, K) float32 from ``origins[n]`` along ``yaws[n] +
    offsets[k]``, the same numbers."""
    origins = np.ascontiguousarray(origins, dtype=np.float64).reshape(-1, 2)
    yaws = np.ascontiguousarray(yaws, dtype=np.float64).reshape(-1)
    if len(yaws) != len(origins):
        raise ValueError(f"expected one yaw per origin, got {len(yaws)} yaws for {len(origins)} origins")
    beams = beam_table(offsets)
    out = np.empty((len(origins), len(beams)), dtype=np.float32)
    _cast_all(origins, yaws, beams, *geometry(obstacles), out)
    return out


@numba.njit(cache=True, error_model="numpy")
def _wrap(angle):
    return (angle + np.pi) % _TWO_PI - np.pi


@numba.njit(cache=True, error_model="numpy")
def _clearance(px, py, edges, circles):
    """:meth:`Obstacles._clearance` of one point against one edge set."""
    best = np.inf
    group_min, group_inside, open_group = np.inf, True, False
    for j in range(edges.shape[0]):
        sx, sy, ex, ey, len2 = edges[j, 0], edges[j, 1], edges[j, 2], edges[j, 3], edges[j, 4]
        if edges[j, 5] and open_group:
            best = min(best, -group_min if group_inside else group_min)
            group_min, group_inside = np.inf, True
        open_group = True
        wx, wy = sx - px, sy - py
        side = wx * ey - wy * ex
        along = min(max(-(wx * ex + wy * ey) / len2, 0.0), 1.0)
        group_min = min(group_min, math.hypot(wx + along * ex, wy + along * ey))
        group_inside = group_inside and side > 0
    if open_group:
        best = min(best, -group_min if group_inside else group_min)
    if circles.shape[0]:
        nearest = np.inf
        for c in range(circles.shape[0]):
            nearest = min(nearest, math.hypot(circles[c, 0] - px, circles[c, 1] - py) - circles[c, 2])
        best = min(best, nearest)
    return best


@numba.njit(cache=True, error_model="numpy")
def _fmin(a, b):
    """np.fmin: the smaller, ignoring a NaN."""
    if np.isnan(b):
        return a
    if np.isnan(a) or b < a:
        return b
    return a


@numba.njit(cache=True, error_model="numpy")
def _cast(px, py, yaw, edges, circles, beams, out):
    """:meth:`Obstacles._cast` of one origin outside every obstacle: float32 distances into ``out`` (K,)."""
    cos_yaw, sin_yaw = math.cos(yaw), math.sin(yaw)
    zero = np.float32(0.0)
    k_beams = beams.shape[0]
    for k in range(k_beams):
        out[k] = _F32_INF
    for j in range(edges.shape[0]):
        sx, sy, ex, ey = edges[j, 0], edges[j, 1], edges[j, 2], edges[j, 3]
        wx, wy = sx - px, sy - py
        side = wx * ey - wy * ex
        reach = np.float32(-side) if side < 0 else _F32_INF
        wxr, wyr = np.float32(cos_yaw * wx + sin_yaw * wy), np.float32(cos_yaw * wy - sin_yaw * wx)
        exr, eyr = np.float32(cos_yaw * ex + sin_yaw * ey), np.float32(cos_yaw * ey - sin_yaw * ex)
        for k in range(k_beams):
            bc, bs = beams[k, 0], beams[k, 1]
            denom = bs * exr - bc * eyr
            numer = bc * wyr - bs * wxr
            slack = min(denom - numer, numer)  # >= 0 exactly on a hit (numpy: sqrt(slack) * 0, NaN on a miss)
            if slack >= zero:
                slack = np.sqrt(slack) * zero
                t = reach / denom
                if not np.isnan(t):
                    out[k] = _fmin(out[k], t if t >= slack else slack)
    for c in range(circles.shape[0]):
        wx, wy = circles[c, 0] - px, circles[c, 1] - py
        excess = np.float32(wx * wx + wy * wy - circles[c, 2] ** 2)
        wxr, wyr = np.float32(cos_yaw * wx + sin_yaw * wy), np.float32(cos_yaw * wy - sin_yaw * wx)
        for k in range(k_beams):
            along = beams[k, 0] * wxr + beams[k, 1] * wyr
            disc = abs(along) * along - excess
            if disc >= zero:  # else the square root is NaN: a miss
                out[k] = _fmin(out[k], along - np.sqrt(disc))


@numba.njit(cache=True, error_model="numpy")
def _edges_for(px, py, inner, every, region):
    """Obstacles._edge_sets for one point: the region's edges inside it, else every edge."""
    if region[4] == 0 or (region[0] <= px <= region[1] and region[2] <= py <= region[3]):
        return inner
    return every


@numba.njit(cache=True, error_model="numpy")
def _cast_all(origins, yaws, beams, inner, every, circles, region, out):
    zero = np.float32(0.0)
    for i in range(origins.shape[0]):
        px, py = origins[i, 0], origins[i, 1]
        edges = _edges_for(px, py, inner, every, region)
        if _clearance(px, py, edges, circles) < 0:  # blocked at the emitter
            out[i, :] = zero
        else:
            _cast(px, py, yaws[i], edges, circles, beams, out[i])


@numba.njit(cache=True, error_model="numpy")
def _observe(published, noise, i, goals, px, py, yaw, picks, params, obs):
    """Copy i's published ranges from its exact ones (``published``, in place: LidarModel._measure_ideal)
    and its observation into ``obs[i]`` (domain.scan.observation_ranges ``beam``, domain.task.observe);
    returns the smallest published range."""
    sigma = np.float32(params[_SIGMA])
    range_min, range_max = np.float32(params[_RANGE_MIN]), np.float32(params[_RANGE_MAX])
    obs_max, zero, last = np.float32(params[_OBS_MAX]), np.float32(0.0), obs.shape[1]
    nearest = _F32_INF
    for k in range(published.shape[0]):
        d = published[k]
        r = d
        if noise.shape[1] and sigma != 0:
            r = (sigma * noise[i, k] if d <= range_max else zero) + d
        r = r if r >= zero else zero
        r = r if r <= range_max else range_max
        published[k] = r
        nearest = min(nearest, r)
    for b in range(picks.shape[0]):
        r = published[picks[b]]
        ok = np.isfinite(r) and r > 0 and r >= range_min and r <= range_max
        r = r if ok else obs_max
        obs[i, b] = min(max(r, zero), obs_max)
    dx, dy = goals[i, 0] - px, goals[i, 1] - py
    obs[i, last - 2] = _wrap(math.atan2(dy, dx) - yaw)
    obs[i, last - 1] = math.hypot(dx, dy)
    return nearest


@numba.njit(cache=True, error_model="numpy")
def observe_starts(distances, noise, poses, goals, picks, params, obs):
    """First observations ``obs`` (n, 26) float32 of episodes starting at ``poses`` (n, 3) aiming at
    ``goals`` (n, 2), from the exact ranges ``distances`` (n, K) float32 of their rays and ``noise`` as
    :func:`step` takes it."""
    published = np.empty(distances.shape[1], dtype=np.float32)
    for i in range(poses.shape[0]):
        published[:] = distances[i]
        _observe(published, noise, i, goals, poses[i, 0], poses[i, 1], poses[i, 2], picks, params, obs)


@numba.njit(cache=True, error_model="numpy")
def step(poses, velocity, steps, v, w, noise, goals, inner, every, circles, region, beams, picks, params,
         obs, outcome, reward, terminated, truncated):
    """One control step of N copies, in place on the state: ``poses`` (N, 3), ``velocity`` (N, 2) (set to
    the applied ``v``, ``w`` (N,)) and ``steps`` (N,) (the episode steps, one more). ``noise`` (N, K) float32
    standard normals of the cast rays (K = len(beams)) or (N, 0) for none, ``goals`` (N, 2), ``inner``,
    ``every``, ``circles``, ``region`` the world's :func:`geometry`, ``beams`` (K, 2) the rays'
    :func:`beam_table`, ``picks`` (24,) the observed rays. Fills ``obs`` (N, 26) float32, ``outcome`` int8,
    ``reward`` float32, ``terminated``, ``truncated`` (N,) (allocated by the caller: arrays made here cost
    more to hand back than the whole step at one copy); returns how many episodes ended."""
    n, k_beams, last = poses.shape[0], beams.shape[0], obs.shape[1]
    dt, goal_radius = params[_DT], np.float32(params[_GOAL_RADIUS])
    reward_goal, reward_collision = np.float32(params[_REWARD_GOAL]), np.float32(params[_REWARD_COLLISION])
    zero = np.float32(0.0)
    published = np.empty(k_beams, dtype=np.float32)
    ended = 0
    for i in range(n):
        steps[i] += 1
        velocity[i, 0], velocity[i, 1] = v[i], w[i]
        # sim.kinematics.integrate (np.sinc written out as numpy computes it)
        turn = w[i] * dt
        x = turn / _TWO_PI
        y = np.pi * (1.0e-20 if x == 0 else x)
        chord = v[i] * dt * (math.sin(y) / y)
        heading = poses[i, 2] + turn / 2
        px = poses[i, 0] + chord * math.cos(heading)
        py = poses[i, 1] + chord * math.sin(heading)
        yaw = _wrap(poses[i, 2] + turn)
        poses[i, 0], poses[i, 1], poses[i, 2] = px, py, yaw
        # Obstacles.sense
        edges = _edges_for(px, py, inner, every, region)
        clear = _clearance(px, py, edges, circles)
        if clear < 0:  # blocked at the emitter
            published[:] = zero
        else:
            _cast(px, py, yaw, edges, circles, beams, published)
        nearest = _observe(published, noise, i, goals, px, py, yaw, picks, params, obs)
        # domain.task.in_bounds and judge
        inside = params[_XMIN] <= px <= params[_XMAX] and params[_YMIN] <= py <= params[_YMAX]
        collision = min(clear, np.float64(nearest)) < params[_COLLISION] or not inside
        success = obs[i, last - 1] < goal_radius and not collision
        terminated[i] = success or collision
        truncated[i] = steps[i] >= params[_MAX_STEPS] and not terminated[i]
        outcome[i] = _SUCCESS if success else _COLLIDED if collision else _TIMEOUT if truncated[i] else RUNNING
        reward[i] = reward_goal if success else reward_collision if collision else zero
        ended += outcome[i] != RUNNING
    return ended


def warm_up() -> None:
    """Compile (or load) the kernels for every argument type the simulator passes them: the first call of
    each otherwise compiles for seconds, which a real-time loop (the virtual robot) cannot wait. Once per
    machine; setup.sh runs it."""
    from sim.lidar import LidarModel, scan
    from sim.vec_env import BatchedNavEnv

    for n in (1, 2):  # one copy's noise rows are contiguous, several copies' strided
        env = BatchedNavEnv("stage2", n)
        env.reset()
        env.step(np.zeros(n, dtype=np.int64))
    scan(load_world("stage2"), np.zeros(3), np.random.default_rng(0), LidarModel.realistic())
