"""Training configuration and its presets.

* ``paper``: the paper's setup: its network (3 x 256), one env copy, one gradient update per env step,
  3000 / 5000 / 5000 episodes on stages 1 / 2 / 3, MSE loss, target copied every 2000 updates.
* ``released``: the released code's variant: 2 x 256 network with dropout 0.2 and its task rules (goal
  0.35 m, collision 0.18 m); otherwise as ``paper``. The released code's bugs stay fixed.
* ``fast``: the tuned default: 32 env copies acting in one batched forward pass, one update of batch 128
  per 8 transitions (each transition is still sampled 16 times on average), learning rate 2.5e-4 annealed
  to 5e-5 over the run, gradient clipping, target copied every 250 updates; trains a stage in minutes.
  (Huber loss was tried and learned far slower with these +200 / -20 rewards: MSE stays.)

``continue_after_goal`` (on in ``paper`` and ``released``, off in ``fast``): a robot that reaches its goal
starts its next episode where it stands, with a new goal, as in the released code's environment (only a
collision or a timeout sends it back to the spawn). Off, every episode starts at the spawn like the
evaluation does; with the fast preset's short budget that gave the more direct paths to the evaluation goals
(on: 100 % success on stage 1 but twice the path length).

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
from dataclasses import asdict, dataclass, replace

from agent.exploration import EpsilonSchedule
from agent.learner import LearnerConfig
from agent.networks import NETWORKS, NetworkSpec
from domain.scan import REDUCTIONS

PRESETS = ("fast", "paper", "released", "general")
GENERATED = "generated"  # the world name that means "procedurally generated arenas"
SENSOR_MODELS = ("ideal", "realistic")

PAPER_EPISODES = {"stage1": 3000, "stage2": 5000, "stage3": 5000}
FAST_EPISODES = {"stage1": 4000, "stage2": 5000, "stage3": 5000}
GENERAL_EPISODES = 30000


@dataclass(frozen=True)
class TrainConfig:
    algo: str = "ddqn"
    world: str = "stage2"
    episodes: int = 3000
    seed: int = 1
    preset: str = "fast"
    task: str = "paper"                    # domain.task.TaskConfig preset: "paper" or "released"
    n_envs: int = 32                       # env copies stepped together
    network: NetworkSpec = NetworkSpec()
    learner: LearnerConfig = LearnerConfig()
    epsilon: EpsilonSchedule = EpsilonSchedule()
    batch_size: int = 64
    replay_size: int = 1_000_000
    learning_starts: int = 64              # transitions in replay before the first update
    transitions_per_update: int = 1        # env transitions collected per gradient update
    continue_after_goal: bool = False      # after an arrival, drive on from there to a new goal (see below)
    sensors: str = "ideal"                 # lidar and actuation models: "ideal" (the paper's) or "realistic"
    randomise: bool = False                # draw the sensor and actuation parameters per episode
    snapshot_every: int = 0                # episodes between copies of the policy in snapshots/ (0: none)
    observation: str = "beam"              # scan reduction to 24 ranges: "beam" or "sector_min" (domain.scan)
    checkpoint_every_s: float = 120.0      # wall-clock seconds between checkpoints
    command: str = ""                      # the command line that started the run (for the model file)

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise ValueError(f"unknown preset {self.preset!r}: expected one of {', '.join(PRESETS)}")
        if self.sensors not in SENSOR_MODELS:
            raise ValueError(f"unknown sensor models {self.sensors!r}: expected one of {', '.join(SENSOR_MODELS)}")
        if self.observation not in REDUCTIONS:
            raise ValueError(f"unknown observation {self.observation!r}: expected one of {', '.join(REDUCTIONS)}")
        if self.task not in ("paper", "released"):
            raise ValueError(f"unknown task rules {self.task!r}: expected 'paper' or 'released'")
        for name in ("episodes", "n_envs", "batch_size", "replay_size", "transitions_per_update"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")

    def to_dict(self) -> dict:
        data = asdict(self)
        data["network"] = self.network.to_dict()
        return data

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)

    @classmethod
    def from_dict(cls, data: dict) -> "TrainConfig":
        data = dict(data)
        data["network"] = NetworkSpec.from_dict(data["network"])
        data["learner"] = LearnerConfig(**data["learner"])
        data["epsilon"] = EpsilonSchedule(**data["epsilon"])
        return cls(**data)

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
                        n_envs=1, learner=LearnerConfig(algo=algo), transitions_per_update=1,
                        continue_after_goal=True)
    if preset == "paper":
        return paper
    if preset == "released":
        return replace(paper, network=NETWORKS["released"], task="released")
    fast = replace(
        paper, n_envs=32, continue_after_goal=False, batch_size=128, transitions_per_update=8,
        learning_starts=5_000, replay_size=300_000,
        learner=LearnerConfig(algo=algo, lr=2.5e-4, lr_final=5e-5, grad_clip=10.0, target_update=250),
        epsilon=EpsilonSchedule(start=1.0, end=0.05, decay=0.995),
    )
    if preset == "fast":
        return fast
    return replace(fast, world=GENERATED, sensors="realistic", randomise=True, replay_size=500_000, snapshot_every=1000,
                   observation="sector_min",
                   epsilon=EpsilonSchedule(start=1.0, end=0.05, decay=0.9995))
