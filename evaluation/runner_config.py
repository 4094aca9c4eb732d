"""How the trial runner behaves (``arena serve`` sets it from :mod:`evaluation.runner_options`)."""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, field_validator

from domain.config import FrozenConfig
from evaluation.battery import BatteryRules
from evaluation.camera import DEFAULT_CAP_MB, DEFAULT_RATE
from evaluation.outcomes import TrialRules
from evaluation.pose_trust import TrustRules
from wire import keys

PoseSource = Literal["tracker", "odom"]
Positive = Annotated[float, Field(gt=0)]  # and finite: FrozenConfig refuses NaN and infinity
NonNegative = Annotated[float, Field(ge=0)]


class RunnerConfig(FrozenConfig):
    sim: bool = False  # virtual robots: the runner resets them itself and runs whole sessions unattended
    pose_source: PoseSource = "tracker"  # the pose that decides; the other one is stored as a second source
    rules: TrialRules = TrialRules()
    trust: TrustRules = TrustRules()  # which poses a trial believes (evaluation.pose_trust)
    robots: tuple[str, ...] = ()  # namespaces followed besides the sessions' and the default "" (--robot)
    max_robots: Annotated[int, Field(ge=1)] = 64  # robot states kept; beyond, the least recently heard idle one goes
    session_refresh: Positive = 1.0  # s between reads of the sessions' namespaces from the store
    pose_timeout: Positive = 0.5  # s (wall clock) without a pose of pose_source: the trial pauses
    pause_limit: Positive = 5.0  # s (wall clock) a trial may stay paused (no pose, tracker lost) before it is interrupted
    start_tolerance: Positive = 0.3  # m: a real robot confirmed at the start must be this close to the spawn
    teleport: bool = True  # with sim: reset the virtual robot to the spawn; False: it drives back like a real one
    return_to_start: bool = False  # a real robot drives itself back to the start after each trial
    return_controller: Literal["path", "policy"] = "path"  # what drives back (evaluation.return_drive)
    start_position_tolerance: Positive = 0.10  # m: driven back, a trial starts only this close to the spawn ...
    start_heading_tolerance: Annotated[float, Field(gt=0, le=math.pi)] = math.radians(15)  # ... and this turned (rad)
    return_timeout: Positive = 60.0  # s of robot time a drive back may take before the operator is asked
    return_margin: NonNegative = 0.10  # m inside the arena's bounds the robot's centre must keep while driving back
    jitter: tuple[NonNegative, NonNegative] = (0.05, 0.1)  # m, rad: uniform spread of the virtual robot's reset pose
    seed: int = 0  # jitter seed, combined with the session id and the slot (reproducible per trial)
    reset_tolerance: Positive = 0.1  # m: a fresh pose this close to the reset pose means the reset took
    reset_timeout: Positive = 3.0  # s to wait for the reset's reply and then for that fresh pose
    select_timeout: Positive = 2.0  # s to wait for the agent to confirm the model a trial needs
    auto_continue: bool = True  # with sim: start the session's next planned trial after each valid one
    live_rate: Positive = 15.0  # Hz: most events per robot per client on the live stream
    flush_interval: Positive = 0.1  # s between batched inserts of samples and messages
    battery: BatteryRules = BatteryRules()  # warn / pause voltages (evaluation.battery)
    estop_hold: Positive = 2.0  # s the service itself publishes zero Twists on a stopped robot's cmd_vel
    camera: str = ""  # the overhead camera's name: frames on [CAMERA/]camera/image_raw/compressed (evaluation.camera)
    record_camera: Annotated[float, Field(gt=0, le=60)] | None = DEFAULT_RATE  # frames/s each trial stores; None: off
    camera_cap_mb: Positive = DEFAULT_CAP_MB  # MB (10^6 bytes) of camera frames one trial may store

    @property
    def teleports(self) -> bool:
        """The runner resets the (virtual) robot to the start before each trial."""
        return self.sim and self.teleport

    @property
    def drives_back(self) -> bool:
        """The robot drives itself back to the start after each trial, and sessions run unattended."""
        return self.return_to_start or (self.sim and not self.teleport)

    @field_validator("robots")
    @classmethod
    def _namespaces(cls, robots: tuple[str, ...]) -> tuple[str, ...]:
        return tuple(keys.check_namespace(ns) for ns in robots)

    @field_validator("camera")
    @classmethod
    def _camera(cls, camera: str) -> str:
        return keys.check_namespace(camera)
