"""The LDS-01 laser scanner: exact ray distances turned into what the sensor and its driver publish.

Beam i of the 360 points ``i`` degrees counter-clockwise from the robot's heading (ROS ``angle_min = 0``,
``angle_increment = 1 deg``). Two models:

* :meth:`LidarModel.ideal` (the paper's simulator): the scanner at the robot centre, all beams at once,
  Gaussian noise of 0.01 m, a beam with no return reads ``range_max``.
* :meth:`LidarModel.realistic` (the default of the virtual robot, ``arena demo``, ``arena reproduce`` and the
  ``general`` training preset), each number from a source:

  - ranges: 0.12-3.5 m (LDS-01 datasheet); true ranges outside them are *no return*;
  - no return published as ``0.0`` (``driver="lds01"``, what ``hls_lfcd_lds_driver`` publishes) or ``inf``
    (``driver="rep117"``);
  - noise growing with distance: sigma 0.010 m under 0.5 m, 3.5 % of the range from 0.5 m (the datasheet's
    precision figures, taken as one standard deviation: the pessimistic reading);
  - dropouts: a beam returns nothing with probability ``dropout`` (dark surfaces), rising linearly to
    ``dropout + glancing_dropout`` as the incidence angle goes from ``glancing_from_deg`` to 90 deg. The
    datasheet gives no rates: these are estimates, which the robustness benchmark varies;
  - the mount: ``base_scan`` sits 0.032 m behind ``base_link`` (the wheel axle, the robot's turning centre)
    in the TurtleBot3 Burger URDF (``turtlebot3_burger.urdf``, joint ``scan_joint``, xyz -0.032 0 0.172);
  - the sweep: 300 rpm, so one scan takes 0.2 s and beam i is measured ``(1 - i / 360) * 0.2`` s before the
    last one; a turning robot's scan is skewed accordingly (the caller supplies the pose at each beam's time).

Whatever a model publishes, the policy sees it through :func:`domain.scan.observation_ranges`.

Why this lives in the simulator and not in ``domain``: a :class:`LidarModel` is the simulator's account of
how the scanner errs (noise, dropouts, the mount offset, the sweep, how the driver encodes no return), used
only to make simulated scans. What the rest of arena needs to know about a scan is either in the scan
itself (a ``LaserScan`` carries its ``angle_min``, ``angle_increment`` and range limits, which
:mod:`domain.scan` reads) or is the observation's fixed layout (:data:`domain.scan.SCAN_BEAMS`,
:data:`domain.scan.OBSERVED_BEAMS`, :data:`domain.scan.OBS_RANGE_MAX`), which the default model matches.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Literal, get_args

import numpy as np
from pydantic import Field, model_validator
from scipy.special import ndtr

from domain.config import FrozenConfig
from domain.scan import OBS_RANGE_MAX, SCAN_BEAMS
from sim import step_kernel

if TYPE_CHECKING:
    from domain.geometry import Obstacles
    from domain.world import World

Driver = Literal["lds01", "rep117"]
DRIVERS: tuple[str, ...] = get_args(Driver)
_INCIDENCE_STEP = math.radians(0.5)  # rad: the neighbour ray that measures each beam's incidence angle


class LidarModel(FrozenConfig):
    """A planar scanner with evenly spread beams over a full turn; see the module docstring."""

    n_beams: int = Field(SCAN_BEAMS, ge=1)
    range_min: float = Field(0.12, ge=0)  # m
    range_max: float = OBS_RANGE_MAX  # m (3.5)
    noise_sigma: float = Field(0.01, ge=0)  # m, range noise std (the floor of it when noise_fraction > 0)
    noise_fraction: float = Field(0.0, ge=0)  # std as a fraction of the range, where that exceeds noise_sigma
    noise_fraction_from: float = 0.5  # m: the fraction applies from this range on
    dropout: float = Field(0.0, ge=0, le=1)  # probability that a beam returns nothing
    glancing_dropout: float = Field(0.0, ge=0, le=1)  # extra dropout probability at 90 deg incidence
    glancing_from_deg: float = 60.0  # incidence where the extra dropout starts
    mount_x: float = 0.0  # m, the scanner ahead (+) or behind (-) the turning centre
    sweep_time: float = Field(0.0, ge=0)  # s per revolution (0: every beam at the scan's time)
    driver: Driver | None = None  # how no return is published: None (ideal: range_max), "lds01" (0.0), "rep117" (inf)

    @model_validator(mode="after")
    def _range_limits_in_order(self) -> LidarModel:
        if not self.range_min < self.range_max:
            raise ValueError(f"range_min ({self.range_min}) must be below range_max ({self.range_max})")
        return self

    @classmethod
    def ideal(cls) -> LidarModel:
        return cls()

    @classmethod
    def realistic(cls, driver: str = "lds01") -> LidarModel:
        return cls(noise_fraction=0.035, dropout=0.01, glancing_dropout=0.5, mount_x=-0.032, sweep_time=0.2,
                   driver=driver)

    @property
    def is_ideal(self) -> bool:
        return self.driver is None

    @property
    def angle_increment(self) -> float:
        return 2 * np.pi / self.n_beams

    @property
    def no_return(self) -> float:
        """What a beam without a return publishes."""
        return {None: self.range_max, "lds01": 0.0, "rep117": math.inf}[self.driver]

    @property
    def needs_incidence(self) -> bool:
        return self.glancing_dropout > 0

    @property
    def has_range_noise(self) -> bool:
        return self.noise_sigma > 0 or self.noise_fraction > 0

    @property
    def has_dropout(self) -> bool:
        return self.dropout > 0 or self.glancing_dropout > 0

    def scaled(self, noise: float = 1.0, dropout: float | None = None) -> LidarModel:
        """This model with its noise multiplied by ``noise`` and (if given) the base dropout replaced."""
        return self.replace(noise_sigma=self.noise_sigma * noise, noise_fraction=self.noise_fraction * noise,
                            dropout=self.dropout if dropout is None else dropout)

    def offsets(self, beams: np.ndarray | None = None) -> np.ndarray:
        """Beam angles (K,) in radians relative to the heading, for beam indices ``beams`` (default all)."""
        beams = np.arange(self.n_beams) if beams is None else np.asarray(beams)
        return beams * self.angle_increment

    def beam_lags(self, beams: np.ndarray | None = None) -> np.ndarray:
        """Seconds (K,) by which each beam's measurement precedes the scan's last beam."""
        beams = np.arange(self.n_beams) if beams is None else np.asarray(beams)
        return self.sweep_time * (1.0 - (beams + 1) / self.n_beams)

    def sigma(self, distances: np.ndarray) -> np.ndarray:
        if not self.noise_fraction:
            return np.float32(self.noise_sigma)
        far = self.noise_fraction * distances
        return np.where(distances >= self.noise_fraction_from, far, np.float32(self.noise_sigma)).astype(np.float32)

    @property
    def noise_channels(self) -> int:
        """Standard normals :meth:`measure` takes per beam: range noise, and a draw for the dropout."""
        return int(self.has_range_noise) + int(self.has_dropout)

    def measure(self, distances: np.ndarray, noise: np.ndarray | None = None,
                incidence: np.ndarray | None = None, dropout: np.ndarray | None = None) -> np.ndarray:
        """Published ranges (float32, same shape as ``distances``) for exact distances. ``noise``: standard
        normals of shape ``distances.shape + (noise_channels,)`` (None: noiseless, no dropouts);
        ``incidence``: each beam's incidence angle in radians (for glancing dropouts); ``dropout``: a base
        dropout probability replacing the model's, broadcast against ``distances`` (domain randomisation)."""
        distances = np.asarray(distances, dtype=np.float32)
        if self.is_ideal and self.dropout == 0 and dropout is None:  # the paper's simulator, on its fast path
            return self._measure_ideal(distances, None if noise is None else noise[..., 0])
        ret = (distances >= self.range_min) & (distances <= self.range_max)
        ranges = distances.copy()
        channel = 0
        if noise is not None and self.has_range_noise:
            ranges += self.sigma(distances) * np.asarray(noise[..., 0], dtype=np.float32)
            channel = 1
        if noise is not None and self.has_dropout:
            base = self.dropout if dropout is None else dropout
            p = np.broadcast_to(np.asarray(base, dtype=np.float64), distances.shape).copy()
            if incidence is not None and self.glancing_dropout > 0:
                start = math.radians(self.glancing_from_deg)
                p += self.glancing_dropout * np.clip((incidence - start) / (math.pi / 2 - start), 0, 1)
            ret &= ndtr(noise[..., channel]) >= p  # the normal draw as a uniform one
        ret &= ranges >= self.range_min  # noise cannot push a return under the minimum or past the maximum
        ret &= ranges <= self.range_max
        return np.where(ret, ranges, np.float32(self.no_return)).astype(np.float32)

    def _measure_ideal(self, distances: np.ndarray, noise: np.ndarray | None) -> np.ndarray:
        if noise is None or self.noise_sigma == 0:
            ranges = distances.copy()
        else:  # noise only on returns; the product with a mask avoids a slow select
            ranges = (distances <= self.range_max) * (np.float32(self.noise_sigma) * np.asarray(noise, np.float32))
            ranges += distances
        np.maximum(ranges, 0, out=ranges)
        return np.minimum(ranges, np.float32(self.range_max), out=ranges)


LDS01 = LidarModel.ideal()


def sense(obstacles: Obstacles, beam_poses: np.ndarray, lidar: LidarModel, beams: np.ndarray | None = None,
          noise: np.ndarray | None = None, dropout: np.ndarray | None = None,
          spread: np.ndarray | None = None) -> np.ndarray:
    """Published ranges (N, K) float32 of beams ``beams`` (K,) (default all), each cast from the robot pose
    (x, y, yaw) at that beam's measurement time: ``beam_poses`` (N, K, 3), or (N, 3) when the robot stood
    still (or the model has no sweep). ``spread`` (g,): cast g rays at these angle offsets around each beam
    instead of one (sharing its pose), giving (N, K * g) in angle order. ``noise``: standard normals
    (N, K * g, lidar.noise_channels) or None."""
    offsets = lidar.offsets(beams)
    sub = np.zeros(1) if spread is None else np.asarray(spread, dtype=np.float64)
    k, g = len(offsets), len(sub)
    beam_poses = np.asarray(beam_poses, dtype=np.float64)
    probe = np.array([0.0, _INCIDENCE_STEP] if lidar.needs_incidence and noise is not None else [0.0])
    yaws = beam_poses[..., 2]
    origins = beam_poses[..., :2] + lidar.mount_x * np.stack([np.cos(yaws), np.sin(yaws)], axis=-1)
    if beam_poses.ndim == 2:  # one origin per robot: every ray from it
        rays = ((offsets[:, None] + sub[None, :]).reshape(-1)[None, :] + probe[:, None]).reshape(-1)
        cast = step_kernel.cast(obstacles, origins, yaws, rays).reshape(len(origins), len(probe), k * g).transpose(0, 2, 1)
    else:  # one origin per beam (a sweep)
        n = beam_poses.shape[0]
        rays = (sub[None, :] + probe[:, None]).reshape(-1)
        cast = step_kernel.cast(obstacles, origins.reshape(-1, 2), (yaws + offsets).reshape(-1), rays)
        cast = cast.reshape(n, k, len(probe), g).transpose(0, 1, 3, 2).reshape(n, k * g, len(probe))
    distances = cast[..., 0]
    incidence = None
    if len(probe) == 2:
        with np.errstate(invalid="ignore", divide="ignore"):
            slope = np.abs(cast[..., 1] - distances) / (np.maximum(distances, 1e-6) * _INCIDENCE_STEP)
        incidence = np.where(np.isfinite(slope), np.arctan(slope), math.pi / 2)
    return lidar.measure(distances, noise, incidence, dropout)


def sweep_poses(poses: np.ndarray, v: np.ndarray, w: np.ndarray, lags: np.ndarray) -> np.ndarray:
    """Poses (N, K, 3) ``lags`` ((K,) or (N, K)) seconds before ``poses`` ((N, 3), or (N, K, 3) per beam), for
    robots that drove (v, w) (N,) at constant velocity over that time: the exact arc, integrated backwards."""
    from sim.kinematics import integrate

    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim == 2:
        poses = poses[:, None, :]
    lags = np.asarray(lags, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64).reshape(-1, 1)
    w = np.asarray(w, dtype=np.float64).reshape(-1, 1)
    return integrate(poses, -v * lags, -w * lags, 1.0)


def scan(
    world: World | Obstacles,
    poses: np.ndarray,
    rng: np.random.Generator | None = None,
    lidar: LidarModel = LDS01,
    velocity: tuple[float, float] | np.ndarray = (0.0, 0.0),
) -> np.ndarray:
    """Full published scans (N, n_beams) float32 from poses (N, 3) x, y, yaw, or (n_beams,) from one pose
    (3,); ``velocity`` (v, w) (or (N, 2)) skews the sweep of a moving robot. ``rng`` draws the noise and
    dropouts; None gives noiseless ranges and no dropouts."""
    poses = np.asarray(poses, dtype=np.float64)
    if poses.shape[-1:] != (3,) or poses.ndim > 2:
        raise ValueError(f"expected poses of shape (3,) or (N, 3), got {poses.shape}")
    flat = poses.reshape(-1, 3)
    obstacles = getattr(world, "obstacles", world)
    vel = np.broadcast_to(np.asarray(velocity, dtype=np.float64), (len(flat), 2))
    if lidar.sweep_time > 0 and np.any(vel):
        beam_poses = sweep_poses(flat, vel[:, 0], vel[:, 1], lidar.beam_lags())
    else:
        beam_poses = flat
    noise = None
    if rng is not None and lidar.noise_channels:
        noise = rng.standard_normal((len(flat), lidar.n_beams, lidar.noise_channels), dtype=np.float32)
    ranges = sense(obstacles, beam_poses, lidar, None, noise)
    return ranges.reshape(poses.shape[:-1] + (lidar.n_beams,))
