"""Training configuration and its presets.

* ``paper``: the paper's setup: its network (3 x 256), one env copy, one gradient update per env step,
  3000 / 5000 / 5000 episodes on stages 1 / 2 / 3, MSE loss, target copied every 2000 updates.
* ``released``: the released code's variant: 2 x 256 network with dropout 0.2 and its task rules (goal
  0.35 m, collision 0.18 m); otherwise as ``paper``. The released code's bugs stay fixed.
* ``fast``: the tuned default: 32 env copies acting in one batched forward pass, one update of batch 128
  per 8 transitions (each transition is still sampled 16 times on average), learning rate 2.5e-4 annealed
  to 5e-5 over the run, gradient clipping, target copied every 250 updates; trains a stage in minutes.
  (Huber loss was tried and learned far slower with these +200 / -20 rewards: MSE stays.)

``anneal_steps`` (off in every preset): the learning rate (``learner.lr_final``) anneals over that many env
steps (all copies) instead of over the run's episodes: Stable-Baselines3's schedules are functions of env
steps, and a benchmark gives both learners the same one.

``continue_after_goal`` (off in every preset): a robot that reaches its goal starts its next episode where it
stands, with a new goal (only a collision or a timeout sends it back to the spawn), as the TurtleBot3
machine-learning examples do. Off, the episode ends on arrival and the next starts at the spawn, as in the
paper's released environment and in the evaluation (on, stage 1 reached 100 % success with the fast
preset's budget but with twice the path length).

Fidelity of the ``paper`` preset beyond the list above: the episode ending on arrival and timeouts stored
as non-terminal (:mod:`agent.replay`) follow the released code, which the paper does not describe; the
epsilon schedule is arena's (the paper states none, the released code decays per gradient step:
:mod:`agent.exploration`).

* ``general``: for arenas the policy never saw. ``world = "generated"``: episodes in procedurally generated
  arenas (``sim.procgen``, a fresh arena every few hundred steps, random starts and headings), the realistic
  LDS-01 and actuation models (``sim.lidar``, ``sim.kinematics``) randomised per episode (latency 0-0.2 s,
  range noise x0.5-2, dropout 0-10 %, motor noise x0.5-2); the nearest return of each 15 deg sector as the
  24 ranges (``sector_min``: thin walls and small cylinders between two beams stay visible; the stage presets
  keep the paper's single beams); the fast preset's learner with a bigger replay
  and a slower epsilon decay for the longer run. A copy of the policy goes to ``snapshots/`` every 1000
  episodes: the shipped model is the snapshot that does best on the *validation* arenas (``arena select``;
  their own seed family, neither trained on nor held out), since DQN's success
  oscillates during training and the last policy is not the best one.
"""

from __future__ import annotations

import json
from typing import Literal, get_args

from pydantic import Field, model_validator

from agent.exploration import EpsilonSchedule
from agent.learner import Algorithm, LearnerConfig, is_double
from agent.networks import NETWORKS, NetworkSpec
from domain.config import FrozenConfig
from domain.scan import REDUCTIONS

Preset = Literal["fast", "paper", "released", "general"]
SensorModels = Literal["ideal", "realistic"]
PRESETS: tuple[str, ...] = get_args(Preset)
GENERATED = "generated"  # the world name that means "procedurally generated arenas"
SENSOR_MODELS: tuple[str, ...] = get_args(SensorModels)

PAPER_EPISODES = {"stage1": 3000, "stage2": 5000, "stage3": 5000}
FAST_EPISODES = {"stage1": 4000, "stage2": 5000, "stage3": 5000}
GENERAL_EPISODES = 30000


class TrainConfig(FrozenConfig):
    """A training run. The algorithm is stored once, here (``algo``); the learner's DDQN switch follows
    from it (:attr:`double`). A run's ``config.json`` is :meth:`to_json`; :meth:`from_dict` also reads the
    files written before that, whose ``learner`` repeats the algorithm (it must agree with ``algo``)."""

    algo: Algorithm = "ddqn"
    world: str = "stage2"
    episodes: int = Field(3000, ge=1)
    seed: int = 1
    preset: Preset = "fast"
    task: Literal["paper", "released"] = "paper"  # domain.task.TaskConfig preset
    n_envs: int = Field(32, ge=1)  # env copies stepped together
    network: NetworkSpec = NetworkSpec()
    learner: LearnerConfig = LearnerConfig()
    epsilon: EpsilonSchedule = EpsilonSchedule()
    batch_size: int = Field(64, ge=1)
    replay_size: int = Field(1_000_000, ge=1)
    learning_starts: int = 64  # transitions in replay before the first update
    transitions_per_update: int = Field(1, ge=1)  # env transitions collected per gradient update
    anneal_steps: int | None = Field(None, ge=1)  # anneal lr over this many env steps; None: over the episodes
    continue_after_goal: bool = False  # after an arrival, drive on from there to a new goal (see below)
    sensors: SensorModels = "ideal"  # lidar and actuation models: "ideal" (the paper's) or "realistic"
    randomise: bool = False  # draw the sensor and actuation parameters per episode
    snapshot_every: int = 0  # episodes between copies of the policy in snapshots/ (0: none)
    observation: Literal[REDUCTIONS] = "beam"  # scan reduction to 24 ranges (domain.scan.REDUCTIONS)
    checkpoint_every_s: float = 120.0  # wall-clock seconds between checkpoints
    command: str = ""  # the command line that started the run (for the model file)

    @model_validator(mode="before")
    @classmethod
    def _algorithm_once(cls, data):
        """A config.json written before the algorithm was stored once repeats it as ``learner.algo``."""
        learner = data.get("learner") if isinstance(data, dict) else None
        if isinstance(learner, dict) and "algo" in learner:
            learner = dict(learner)
            repeated = learner.pop("algo")
            if repeated != data.get("algo", cls.model_fields["algo"].default):
                raise ValueError(f"algo {data.get('algo')!r} and learner.algo {repeated!r} disagree")
            data = {**data, "learner": learner}
        return data

    @property
    def double(self) -> bool:
        """The learner's switch: DDQN's target for ``algo == "ddqn"``, DQN's for ``"dqn"``."""
        return is_double(self.algo)

    def to_dict(self) -> dict:
        return self.model_dump(mode="json")

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)

    @classmethod
    def from_dict(cls, data: dict) -> TrainConfig:
        return cls.model_validate(data)

    @property
    def generated(self) -> bool:
        return self.world == GENERATED


def default_episodes(preset: str, world: str) -> int:
    if preset == "general":
        return GENERAL_EPISODES
    table = FAST_EPISODES if preset == "fast" else PAPER_EPISODES
    return table.get(world, max(table.values()))


def preset_config(preset: str, *, algo: str, world: str, episodes: int | None = None, seed: int = 1,
                  command: str = "") -> TrainConfig:
    """The configuration of ``preset`` for one algorithm and world."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}: expected one of {', '.join(PRESETS)}")
    episodes = episodes or default_episodes(preset, world)
    paper = TrainConfig(algo=algo, world=world, episodes=episodes, seed=seed, preset=preset, command=command,
                        n_envs=1, transitions_per_update=1)
    if preset == "paper":
        return paper
    if preset == "released":
        return paper.replace(network=NETWORKS["released"], task="released")
    fast = paper.replace(
        n_envs=32, batch_size=128, transitions_per_update=8,
        learning_starts=5_000, replay_size=300_000,
        learner=LearnerConfig(lr=2.5e-4, lr_final=5e-5, grad_clip=10.0, target_update=250),
        epsilon=EpsilonSchedule(start=1.0, end=0.05, decay=0.995),
    )
    if preset == "fast":
        return fast
    return fast.replace(world=GENERATED, sensors="realistic", randomise=True, replay_size=500_000, snapshot_every=1000,
                        observation="sector_min",
                        epsilon=EpsilonSchedule(start=1.0, end=0.05, decay=0.9995))
