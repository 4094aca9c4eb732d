"""What a study runs: stored as ``study.json`` in its folder, so a rerun resumes the same study and a
different one is refused instead of mixing results."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator

from agent.config import GENERATED, preset_config
from agent.learner import Algorithm
from domain.config import FrozenConfig

SPEC = "study.json"
STAGES = ("stage1", "stage2", "stage3")
EVALUATION_GOALS = 4  # every shipped and generated world has four evaluation goals


class StudySpec(FrozenConfig):
    """One study. ``preset`` is ``arena train``'s; ``general`` trains in generated arenas (so per algorithm
    and seed, not per world) and evaluates on every world of ``worlds`` plus the held-out set."""

    algos: tuple[Algorithm, ...] = ("dqn", "ddqn")
    worlds: tuple[str, ...] = STAGES
    seeds: int = Field(5, ge=1, le=100)  # training seeds 1..seeds
    preset: Literal["paper", "fast", "general"] = "fast"
    episodes: int | None = Field(None, ge=1)  # per training; None: the preset's for the world
    protocol: Literal["arena", "paper"] = "arena"  # paper: each goal once (4 trials per model and world)
    trials: int = Field(25, ge=1)  # per goal under the arena protocol
    eval_seed: int = 0
    command: str = ""

    @field_validator("algos", "worlds")
    @classmethod
    def _distinct(cls, value: tuple) -> tuple:
        if not value:
            raise ValueError("must name at least one")
        if len(set(value)) != len(value):
            raise ValueError(f"names repeat: {list(value)}")
        return value

    @property
    def trials_per_goal(self) -> int:
        return 1 if self.protocol == "paper" else self.trials

    @property
    def protocol_label(self) -> str:
        if self.protocol == "paper":
            return "the paper's protocol: 4 trials per model and world, the four goals once each"
        per_model = EVALUATION_GOALS * self.trials
        return f"arena's protocol: the four goals x {self.trials} trials each ({per_model} per model and world)"

    @property
    def training_worlds(self) -> tuple[str, ...]:
        return (GENERATED,) if self.preset == "general" else self.worlds

    def evaluation_worlds(self, trained_on: str) -> tuple[str, ...]:
        """A stage model is tested in its own world (as in the paper); a general one on every world named
        and on each committed held-out world (names or YAML paths, as ``load_world`` takes them)."""
        if trained_on != GENERATED:
            return (trained_on,)
        from sim.procgen import held_out_paths

        return (*self.worlds, *(str(p) for p in held_out_paths()))

    def train_config(self, algo: str, world: str, seed: int):
        return preset_config(self.preset, algo=algo, world=world, episodes=self.episodes, seed=seed,
                             command=self.command)

    def same_study(self, other: StudySpec) -> bool:
        return self.model_dump(exclude={"command"}) == other.model_dump(exclude={"command"})


def load_or_store(spec: StudySpec, out: Path) -> StudySpec:
    """Write ``spec`` into a new study folder; in an existing one, check it is the same study."""
    path = Path(out) / SPEC
    if path.exists():
        stored = StudySpec.model_validate(json.loads(path.read_text()))
        if not stored.same_study(spec):
            raise ValueError(f"{out} holds another study ({path}: {stored.model_dump(exclude={'command'})}); "
                             "rerun it with the same options to resume, or choose another --out")
        return stored
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(spec.model_dump(mode="json"), indent=2) + "\n")
    return spec
