"""Training speed: arena's DDQN trainer against Stable-Baselines3's DQN on the same task.

Both sides learn on stage 2 with the paper's network (3 x 256, ReLU), batch 128, Adam at 2.5e-4, gamma
0.99, one gradient update per 8 env transitions, a target copy every 250 updates and one torch thread.
arena steps 32 copies of its batched env and acts for all of them in one forward pass; SB3 steps the
Gymnasium env ``arena/TurtleBot3Nav-v0`` (one copy, its usual setup; ``train_freq=8``).

* throughput (always): env steps/s over a fixed number of steps, median of ``--repeats`` alternating runs;
* time to 95 % (without ``--quick``): training wall time until the greedy policy reaches >= 95 % success
  on stage 2 with the evaluation protocol (4 goals x 25 trials, epsilon 0), checked every ``--check-every``
  training seconds (evaluation time is not counted), up to ``--budget-min`` minutes per side.

    python bench/train.py --quick       # throughput only, a few minutes
    python bench/train.py               # throughput and time to 95 %
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import torch  # noqa: E402

from agent.config import preset_config  # noqa: E402
from agent.evaluate import run_trials, summarise  # noqa: E402
from agent.model_file import QModel, action_spec, observation_spec  # noqa: E402
from agent.networks import configure_torch_for_cpu  # noqa: E402
from agent.train import Trainer  # noqa: E402
from bench.report import table, write_section  # noqa: E402
from domain.task import task_config  # noqa: E402
from domain.world import load_world  # noqa: E402

WORLD, TARGET = "stage2", 0.95


def arena_config(learning_starts: int):
    config = preset_config("fast", algo="ddqn", world=WORLD, episodes=10**7, seed=1)
    return config.replace(learning_starts=learning_starts, learner=config.learner.replace(lr_final=None),
                          checkpoint_every_s=1e9)


def sb3_model(learning_starts: int, total_steps: int, explore_steps: int = 100_000):
    import gymnasium
    from stable_baselines3 import DQN

    import sim  # noqa: F401  (registers the Gymnasium id)

    env = gymnasium.make(sim.ENV_ID, world=WORLD)
    c = arena_config(learning_starts)
    return DQN("MlpPolicy", env, learning_rate=c.learner.lr, buffer_size=c.replay_size,
               learning_starts=learning_starts, batch_size=c.batch_size, gamma=c.learner.gamma,
               train_freq=c.transitions_per_update, gradient_steps=1,
               target_update_interval=c.learner.target_update * c.transitions_per_update,
               exploration_fraction=min(1.0, explore_steps / total_steps), exploration_final_eps=0.05,
               max_grad_norm=c.learner.grad_clip,
               policy_kwargs={"net_arch": list(c.network.hidden)}, seed=1, device="cpu", verbose=0)


def network_metadata() -> dict:
    """What check_model needs to accept a bench network for the paper's task."""
    return {"observation": observation_spec(), "actions": action_spec(task_config("paper")),
            "network": arena_config(0).network.to_dict(), "world": WORLD, "algorithm": "dqn"}


class Evaluator:
    """Greedy evaluation with the paper's protocol, its own time kept off the training clock."""

    def __init__(self) -> None:
        self.world, self.task = load_world(WORLD), task_config("paper")
        self.spent = 0.0

    def success(self, network: torch.nn.Module, metadata: dict) -> float:
        """Success rate (0-1) of the greedy policy over 4 goals x 25 trials."""
        start = time.monotonic()
        network.eval()
        rate = summarise(run_trials(QModel(network, metadata, "bench"), self.world, self.task, trials=25), 0.2)
        network.train()
        self.spent += time.monotonic() - start
        return rate["success_rate"]


def arena_throughput(steps: int, learning_starts: int) -> float:
    arena_settings(True)
    with tempfile.TemporaryDirectory() as out:
        trainer = Trainer(arena_config(learning_starts), Path(out))
        start = time.monotonic()
        trainer.run(stop=lambda: trainer.progress.env_steps >= steps, progress_bar=False)
        return trainer.progress.env_steps / (time.monotonic() - start)


def arena_settings(on: bool) -> None:
    """arena flushes denormals (configure_torch_for_cpu); SB3 runs with torch's default, as it ships."""
    torch.set_flush_denormal(on)


def sb3_throughput(steps: int, learning_starts: int) -> float:
    arena_settings(False)
    model = sb3_model(learning_starts, steps)
    start = time.monotonic()
    model.learn(total_timesteps=steps)
    return steps / (time.monotonic() - start)


def arena_time_to_target(budget_s: float, check_every: float) -> tuple[float | None, int, float]:
    evaluator = Evaluator()
    arena_settings(True)
    with tempfile.TemporaryDirectory() as out:
        config = preset_config("fast", algo="ddqn", world=WORLD, seed=1)  # exactly `arena train`'s run
        trainer = Trainer(config.replace(checkpoint_every_s=1e9), Path(out))
        start, state = time.monotonic(), {"next": check_every, "reached": None, "rate": 0.0}

        def stop() -> bool:
            elapsed = time.monotonic() - start - evaluator.spent
            if elapsed >= state["next"]:
                state["rate"] = evaluator.success(trainer.learner.online, trainer.model_metadata())
                print(f"  arena DDQN  {elapsed:6.0f} s  {trainer.progress.env_steps:8d} steps  "
                      f"success {state['rate']:.0%}", flush=True)
                state["next"] = elapsed + check_every
                if state["rate"] >= TARGET:
                    state["reached"] = elapsed
            return state["reached"] is not None or elapsed >= budget_s

        trainer.run(stop=stop, progress_bar=False)
        if state["reached"] is None:  # the run's episodes ended between two checks: judge the final policy
            elapsed = time.monotonic() - start - evaluator.spent
            state["rate"] = evaluator.success(trainer.learner.online, trainer.model_metadata())
            if state["rate"] >= TARGET and elapsed <= budget_s:
                state["reached"] = elapsed
        return state["reached"], trainer.progress.env_steps, state["rate"]


def sb3_time_to_target(budget_s: float, check_every: float) -> tuple[float | None, int, float]:
    from stable_baselines3.common.callbacks import BaseCallback

    evaluator = Evaluator()
    arena_settings(False)
    total = 5_000_000
    model = sb3_model(5_000, total)
    metadata = network_metadata()
    network = torch.nn.Sequential(model.q_net.features_extractor, model.q_net.q_net)
    state = {"next": check_every, "reached": None, "rate": 0.0}

    class Check(BaseCallback):
        def _on_training_start(self) -> None:
            self.start = time.monotonic()

        def _on_step(self) -> bool:
            elapsed = time.monotonic() - self.start - evaluator.spent
            if elapsed >= state["next"]:
                state["rate"] = evaluator.success(network, metadata)
                print(f"  SB3 DQN     {elapsed:6.0f} s  {self.num_timesteps:8d} steps  "
                      f"success {state['rate']:.0%}", flush=True)
                state["next"] = elapsed + check_every
                if state["rate"] >= TARGET:
                    state["reached"] = elapsed
            return state["reached"] is None and elapsed < budget_s

    check = Check()
    model.learn(total_timesteps=total, callback=check)
    return state["reached"], model.num_timesteps, state["rate"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="throughput only")
    ap.add_argument("--steps", type=int, default=12_000, help="env steps per throughput run (default 12000)")
    ap.add_argument("--repeats", type=int, default=3, help="throughput runs per side (default 3)")
    ap.add_argument("--budget-min", type=float, default=15.0, help="time-to-95%% cap for arena, minutes (default 15)")
    ap.add_argument("--sb3-budget-min", type=float, default=15.0, help="the same cap for SB3 (default 15)")
    ap.add_argument("--check-every", type=float, default=30.0, help="training seconds between evaluations (default 30)")
    args = ap.parse_args()
    configure_torch_for_cpu(1)
    warmup = 2_000  # both sides update from here on, so most measured steps include learning

    ours, theirs = [], []
    for i in range(args.repeats):
        ours.append(arena_throughput(args.steps, warmup))
        theirs.append(sb3_throughput(args.steps, warmup))
        print(f"throughput run {i + 1}: arena {ours[-1]:,.0f} steps/s, SB3 {theirs[-1]:,.0f} steps/s", flush=True)
    a, s = statistics.median(ours), statistics.median(theirs)
    rows = [[f"env steps/s while training (median of {args.repeats} x {args.steps} steps)",
             f"{a:,.0f}", f"{s:,.0f}", f"{a / s:.1f}x"]]

    command = " ".join(["python", "bench/train.py", *sys.argv[1:]])
    if not args.quick:
        budget = args.budget_min * 60
        reached, steps, rate = arena_time_to_target(budget, args.check_every)
        sb3_reached, sb3_steps, sb3_rate = sb3_time_to_target(args.sb3_budget_min * 60, args.check_every)

        def cell(t, n, r, cap):
            return f"{t / 60:.1f} min ({n:,} steps)" if t is not None else f"not within {cap:g} min ({r:.0%} at {n:,} steps)"

        ratio = "-"
        if reached and sb3_reached:
            ratio = f"{sb3_reached / reached:.1f}x faster"
        elif reached:  # SB3 still short of the target at its cap: arena is at least cap / reached faster
            ratio = f"> {args.sb3_budget_min * 60 / reached:.1f}x faster"
        rows.append([f"training time to >= {TARGET:.0%} success on {WORLD} (4 goals x 25 trials, epsilon 0)",
                     cell(reached, steps, rate, args.budget_min),
                     cell(sb3_reached, sb3_steps, sb3_rate, args.sb3_budget_min), ratio])
    body = (f"## DDQN training speed (`{command}`)\n\n"
            "Same network (3 x 256), batch 128, one update per 8 env transitions, one torch thread; arena steps "
            "32 batched env copies and flushes denormals, SB3 steps the Gymnasium env with its own defaults "
            "(Huber loss, torch's float settings). Wall times exclude evaluation. Both learners oscillate, so "
            "the time to the target depends on when the 30 s checks catch a good policy.\n\n"
            + table(["", "arena", "Stable-Baselines3 DQN", "arena vs SB3"], rows))
    print(body)
    write_section("train", body)


if __name__ == "__main__":
    main()
