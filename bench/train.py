"""Training: arena's trainer against Stable-Baselines3's DQN on stage 2, in env steps (and time) to 95 %.

Two pairings, each run for every seed in ``--seeds``:

* ``like`` (like for like): DQN on both sides with the same settings: the paper's network (3 x 256, ReLU),
  MSE loss (SB3's fixed Huber loss swapped for MSE, :func:`sb3_model`'s ``MseDQN``: Huber with a constant
  rate reached at most 79 % by 348k env steps on arena's side), Adam at 2.5e-4 annealed linearly to 5e-5
  over the cap's env steps (arena's ``TrainConfig.anneal_steps``, SB3's learning-rate schedule), gamma 0.99,
  gradient norm clipped at 10,
  batch 128, replay 300k, learning from 5000 transitions, 32 env copies with one gradient update per 8
  transitions (SB3: ``train_freq=1`` vec step, ``gradient_steps=4``), a hard target copy every 256 updates
  (2048 transitions), epsilon linear from 1.0 to 0.05 over the first 100k env steps (arena's
  ``EpsilonSchedule.linear_steps``, SB3's ``exploration_fraction`` of the same steps).
* ``best`` (each at its best): arena's ``fast`` preset exactly as ``arena train --preset fast --algo ddqn``
  runs it (DDQN, MSE, learning rate annealed 2.5e-4 -> 5e-5 over 5000 episodes, epsilon x0.995 per episode,
  32 copies) against SB3's DQN with RL Baselines3 Zoo's tuned LunarLander-v2 hyperparameters (the zoo's
  closest task: a small vector observation, a handful of actions, shaped rewards): one env, 2 x 256, lr
  8.8e-4, batch 32, replay 1M, learning from the start, 16 updates every 16 steps, target every 10k steps,
  epsilon 1.0 -> 0.1 over the first 30k steps (the zoo's 0.2 of 150k).

Every run trains until its greedy policy reaches >= 95 % success on stage 2 with the evaluation protocol
(``agent.evaluate.run_trials``: 4 goals x 25 trials, epsilon 0, the same function and seed for both), checked
every ``--eval-every`` env steps (the same steps for both sides), or until ``--cap-steps``. Evaluation time
is kept off the training clock. Both sides run in this process with one torch thread and arena's float
settings (``configure_torch_for_cpu``: denormals flushed). Each run is appended as one JSON line to
``--out`` as it finishes; ``--from FILE`` renders the BENCHMARKS section from such a file.

    python bench/train.py --quick                     # 1 seed, small cap: a few minutes
    python bench/train.py                             # 3 seeds x 2 pairings
    python bench/train.py --from artifacts/train_runs.jsonl
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from unittest import mock

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import torch  # noqa: E402
from torch.nn import functional as F  # noqa: E402

from agent.config import TrainConfig, preset_config  # noqa: E402
from agent.evaluate import run_trials, summarise  # noqa: E402
from agent.exploration import EpsilonSchedule  # noqa: E402
from agent.model_file import QModel, action_spec, observation_spec  # noqa: E402
from agent.networks import NetworkSpec, configure_torch_for_cpu  # noqa: E402
from agent.train import Trainer  # noqa: E402
from bench.report import table, write_section  # noqa: E402
from domain.task import task_config  # noqa: E402
from domain.world import load_world  # noqa: E402

WORLD, TARGET = "stage2", 0.95
PAIRINGS = ("like", "best")
LEARNERS = ("arena", "sb3")
LIKE_EXPLORE_STEPS = 100_000
ZOO = {"learning_rate": 8.8e-4, "batch_size": 32, "buffer_size": 1_000_000, "learning_starts": 0,
       "gamma": 0.99, "target_update_interval": 10_000, "train_freq": 16, "gradient_steps": -1,
       "exploration_final_eps": 0.1, "net_arch": [256, 256], "explore_steps": 30_000}  # 0.2 x 1.5e5
DEFAULT_OUT = Path(__file__).resolve().parent.parent / "artifacts" / "train_runs.jsonl"


def like_config(seed: int, cap: int) -> TrainConfig:
    """arena's side of the like-for-like pairing: the fast preset's learner made DQN, its learning rate
    annealed over the cap's env steps, linear epsilon by env steps, target every 256 updates."""
    config = preset_config("fast", algo="dqn", world=WORLD, episodes=10**7, seed=seed)
    return config.replace(learner=config.learner.replace(target_update=256), anneal_steps=cap,
                          epsilon=EpsilonSchedule(start=1.0, end=0.05, linear_steps=LIKE_EXPLORE_STEPS),
                          checkpoint_every_s=1e9)


def best_config(seed: int) -> TrainConfig:
    """arena's side of best vs best: exactly ``arena train --preset fast --algo ddqn --world stage2``."""
    return preset_config("fast", algo="ddqn", world=WORLD, seed=seed).replace(checkpoint_every_s=1e9)


def sb3_model(pairing: str, seed: int, cap: int):
    from stable_baselines3 import DQN
    from stable_baselines3.common.env_util import make_vec_env

    import sim  # noqa: F401  (registers the Gymnasium id)

    class MseDQN(DQN):
        """SB3's DQN with the MSE loss in place of its fixed Huber loss; nothing else changes (its ``train``
        calls ``torch.nn.functional.smooth_l1_loss``, swapped for ``mse_loss`` while it runs)."""

        def train(self, gradient_steps: int, batch_size: int = 100) -> None:
            with mock.patch.object(F, "smooth_l1_loss", F.mse_loss):
                super().train(gradient_steps, batch_size)

    if pairing == "like":
        c = like_config(seed, cap)
        lr, final = c.learner.lr, c.learner.lr_final
        env = make_vec_env(sim.ENV_ID, n_envs=c.n_envs, seed=seed, env_kwargs={"world": WORLD, "render_mode": None})
        return MseDQN("MlpPolicy", env, learning_rate=lambda remaining: final + (lr - final) * remaining,
                      buffer_size=c.replay_size,
                      learning_starts=c.learning_starts, batch_size=c.batch_size, gamma=c.learner.gamma,
                      train_freq=1, gradient_steps=c.n_envs // c.transitions_per_update,
                      target_update_interval=c.learner.target_update * c.transitions_per_update,
                      exploration_initial_eps=c.epsilon.start, exploration_final_eps=c.epsilon.end,
                      exploration_fraction=min(1.0, c.epsilon.linear_steps / cap), max_grad_norm=c.learner.grad_clip,
                      policy_kwargs={"net_arch": list(c.network.hidden)}, seed=seed, device="cpu", verbose=0)
    z = ZOO
    env = make_vec_env(sim.ENV_ID, n_envs=1, seed=seed, env_kwargs={"world": WORLD, "render_mode": None})
    return DQN("MlpPolicy", env, learning_rate=z["learning_rate"], buffer_size=z["buffer_size"],
               learning_starts=z["learning_starts"], batch_size=z["batch_size"], gamma=z["gamma"],
               train_freq=z["train_freq"], gradient_steps=z["gradient_steps"],
               target_update_interval=z["target_update_interval"], exploration_final_eps=z["exploration_final_eps"],
               exploration_fraction=min(1.0, z["explore_steps"] / cap),
               policy_kwargs={"net_arch": z["net_arch"]}, seed=seed, device="cpu", verbose=0)


def sb3_metadata(hidden) -> dict:
    """What QModel needs of a bench network for the paper's task."""
    return {"observation": observation_spec(), "actions": action_spec(task_config("paper")),
            "network": NetworkSpec(hidden=tuple(hidden)).to_dict(), "world": WORLD, "algorithm": "dqn"}


class Checks:
    """The evaluations of one run at fixed env steps, their time kept off the training clock."""

    def __init__(self, every: int, cap: int) -> None:
        self.world, self.task = load_world(WORLD), task_config("paper")
        self.every, self.cap, self.next = every, cap, every
        self.started = time.monotonic()
        self.eval_s, self.log, self.reached = 0.0, [], None  # reached: (env steps, training seconds)

    def train_s(self) -> float:
        return time.monotonic() - self.started - self.eval_s

    def due(self, steps: int) -> bool:
        return steps >= self.next

    def check(self, steps: int, network: torch.nn.Module, metadata: dict, label: str) -> bool:
        """Evaluate at ``steps``; True when the run should stop (target reached or cap)."""
        elapsed = self.train_s()
        start = time.monotonic()
        network.eval()
        trials = run_trials(QModel(network, metadata, "bench"), self.world, self.task, trials=25)
        network.train()
        rate = summarise(trials, 0.2)["success_rate"]
        self.eval_s += time.monotonic() - start
        self.log.append([steps, round(rate, 3)])
        print(f"  {label:24s} {steps:8d} steps {elapsed:6.0f} s  success {rate:.0%}", flush=True)
        self.next = steps + self.every
        if rate >= TARGET:
            self.reached = (steps, elapsed)
        return self.reached is not None or steps >= self.cap

    def record(self, steps: int, train_s: float) -> dict:
        reached_steps, reached_s = self.reached or (None, None)
        return {"reached_steps": reached_steps, "reached_s": None if reached_s is None else round(reached_s, 1),
                "steps": steps, "train_s": round(train_s, 1), "eval_s": round(self.eval_s, 1),
                "steps_per_s": round(steps / train_s, 1), "checks": self.log}


def arena_run(pairing: str, seed: int, cap: int, every: int) -> dict:
    config = like_config(seed, cap) if pairing == "like" else best_config(seed)
    label = f"{pairing} arena {config.algo.upper()} s{seed}"
    with tempfile.TemporaryDirectory() as out:
        trainer = Trainer(config, Path(out))
        checks = Checks(every, cap)
        state = {"stop": False, "train_s": 0.0}

        def stop() -> bool:
            steps = trainer.progress.env_steps
            if checks.due(steps):
                state["stop"] = checks.check(steps, trainer.learner.online, trainer.model_metadata(), label)
            state["train_s"] = checks.train_s()
            return state["stop"]

        trainer.run(stop=stop, progress_bar=False)
        steps = trainer.progress.env_steps
        if not state["stop"]:  # the preset's episodes ended between two checks: judge the final policy
            checks.check(steps, trainer.learner.online, trainer.model_metadata(), label)
        return {"algo": config.algo, **checks.record(steps, state["train_s"])}


def sb3_run(pairing: str, seed: int, cap: int, every: int) -> dict:
    from stable_baselines3.common.callbacks import BaseCallback

    model = sb3_model(pairing, seed, cap)
    network = torch.nn.Sequential(model.q_net.features_extractor, model.q_net.q_net)
    metadata = sb3_metadata(model.policy.net_arch)
    label = f"{pairing} SB3 DQN s{seed}"
    state = {"train_s": 0.0, "checks": None}

    class Check(BaseCallback):
        def _on_training_start(self) -> None:
            state["checks"] = Checks(every, cap)

        def _on_step(self) -> bool:
            checks = state["checks"]
            stop = checks.due(self.num_timesteps) and checks.check(self.num_timesteps, network, metadata, label)
            state["train_s"] = checks.train_s()
            return not stop

    model.learn(total_timesteps=cap, callback=Check())
    return {"algo": "dqn", **state["checks"].record(model.num_timesteps, state["train_s"])}


# --- the report ---------------------------------------------------------------------------------------------
def _median(values: list[float]) -> float:
    return statistics.median(values) if values else math.nan


def summary(runs: list[dict]) -> dict:
    """Median and range of steps and time to the target; a run that never got there counts as beyond the
    cap (infinity), so it can only raise the median."""
    steps = sorted(r["reached_steps"] if r["reached_steps"] is not None else math.inf for r in runs)
    times = sorted(r["reached_s"] if r["reached_s"] is not None else math.inf for r in runs)
    return {"n": len(runs), "reached": sum(r["reached_steps"] is not None for r in runs),
            "steps": steps, "times": times, "median_steps": _median(steps), "median_s": _median(times),
            "cap": max(r["checks"][-1][0] if r["checks"] else r["steps"] for r in runs),
            "steps_per_s": _median([r["steps_per_s"] for r in runs])}


def _fmt_steps(v: float) -> str:
    return "not reached" if math.isinf(v) else f"{v:,.0f}"


def _span(values: list[float], fmt) -> str:
    """Median (min - max), or just "not reached" where no run got there."""
    if math.isinf(values[0]):
        return "not reached"
    return f"{fmt(statistics.median(values))} ({fmt(values[0])} - {fmt(values[-1])})"


def _fmt_min(v: float) -> str:
    return "not reached" if math.isinf(v) else f"{v / 60:.1f} min"


def cells(s: dict, caps: list[int]) -> list[str]:
    cap = f"cap {max(caps):,} steps"
    steps, times = _span(s["steps"], _fmt_steps), _span(s["times"], _fmt_min)
    return [f"{s['reached']} of {s['n']} ({cap})", steps, times, f"{s['steps_per_s']:,.0f}"]


def render(header: dict, runs: list[dict]) -> str:
    names = {"like": "(a) like for like", "best": "(b) each at its best"}
    who = {("like", "arena"): "arena DQN", ("like", "sb3"): "SB3 DQN",
           ("best", "arena"): "arena DDQN, `fast` preset", ("best", "sb3"): "SB3 DQN, zoo LunarLander settings"}
    rows, summaries = [], {}
    for pairing in PAIRINGS:
        for learner in LEARNERS:
            mine = [r for r in runs if r["pairing"] == pairing and r["learner"] == learner]
            if mine:
                summaries[pairing, learner] = s = summary(mine)
                rows.append([names[pairing], who[pairing, learner], ", ".join(str(r["seed"]) for r in mine),
                             *cells(s, [r["cap"] for r in mine])])
    lines = []
    for pairing in PAIRINGS:
        a, b = summaries.get((pairing, "arena")), summaries.get((pairing, "sb3"))
        if a and b and not (math.isinf(a["median_steps"]) and math.isinf(b["median_steps"])):
            if math.isinf(b["median_steps"]):
                ratio = "the median arena run reached it, the median SB3 run did not"
            elif math.isinf(a["median_steps"]):
                ratio = "the median SB3 run reached it, the median arena run did not"
            else:
                ratio = f"SB3 / arena = {b['median_steps'] / a['median_steps']:.2f}"
            lines.append(f"{names[pairing]}: median env steps to {TARGET:.0%}: {ratio}"
                         + f"; median env steps/s while training, arena / SB3 = {a['steps_per_s'] / b['steps_per_s']:.2f}.")
    most = max((v["n"] for v in summaries.values()), default=0)
    lines += [f"{who[key]} ({names[key[0]]}): {v['n']} seed(s) only, the others {most}: the run ended before "
              "the rest." for key, v in summaries.items() if v["n"] < most]
    a, b = summaries.get(("like", "arena")), summaries.get(("like", "sb3"))
    if a and b:
        met = a["median_steps"] < b["median_steps"]
        lines.append(f"Target: arena's DQN reaches {TARGET:.0%} on {WORLD} in fewer env steps than SB3's DQN, like "
                     f"for like, median of {min(a['n'], b['n'])} seeds: arena {_fmt_steps(a['median_steps'])}, SB3 "
                     f"{_fmt_steps(b['median_steps'])}: target {'met' if met else 'NOT met'}"
                     + ("" if min(a["n"], b["n"]) >= 3 else " (fewer than the 3 seeds asked for)") + ".")
    load = header.get("load")
    return (f"## Training: arena vs Stable-Baselines3 DQN, env steps to {TARGET:.0%} (`{header['command']}`)\n\n"
            f"Each run trains until its greedy policy reaches >= {TARGET:.0%} success on {WORLD} (4 goals x 25 trials, "
            f"epsilon 0, `agent.evaluate.run_trials` with its default realistic sensor models, the same for both), "
            f"checked every {header['eval_every']:,} env steps on both sides, up to the cap. (a) like for like: DQN on "
            "both sides, 3 x 256, MSE loss (SB3's fixed Huber swapped for MSE: with Huber and a constant rate arena's "
            "DQN reached at most 79 % by 348k steps), Adam at 2.5e-4 annealed linearly to 5e-5 over the cap's env "
            "steps on both sides, batch 128, replay 300k, "
            "learning from 5000 transitions, 32 env copies (SB3: a DummyVecEnv of `arena/TurtleBot3Nav-v0`), one "
            "update per 8 transitions, target copied every 256 updates, gradient norm clipped at 10, epsilon linear "
            "1.0 -> 0.05 over the first 100k env steps. (b) each at its best: arena's `fast` preset as `arena train` "
            "runs it (DDQN, MSE, learning rate annealed 2.5e-4 -> 5e-5 over 5000 episodes, epsilon x0.995 per "
            "episode) against SB3's DQN with RL Baselines3 Zoo's tuned LunarLander-v2 hyperparameters (one env, "
            "2 x 256, lr 8.8e-4, batch 32, one update per transition in blocks of 16, target every 10k steps, "
            "epsilon 1.0 -> 0.1 over 30k steps). Env steps are machine-independent; times are training wall time "
            "without the evaluations, one torch thread, denormals flushed on both sides, runs one after another. "
            "A run that never reached the target counts as beyond the cap, so it can only raise a median. "
            + (f"Load average at the start: {load:.2f} on {os.cpu_count()} cores shared with other work.\n\n"
               if load is not None else "\n\n")
            + table(["pairing", "learner", "seeds", f"reached {TARGET:.0%}", "env steps to 95 %: median (range)",
                     "training time to 95 %: median (range)", "env steps/s while training (median)"], rows)
            + "\n\n" + "\n\n".join(lines))


def read_runs(path: Path) -> tuple[dict, list[dict]]:
    header, runs = {}, []
    for line in path.read_text().splitlines():
        if line.strip():
            row = json.loads(line)
            if row.get("kind") == "start":
                header = header or row
            else:
                runs.append(row)
    return header, runs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="1,2,3", help="comma-separated seeds (default 1,2,3)")
    ap.add_argument("--pairings", default="like,best", help="like, best or both (default like,best)")
    ap.add_argument("--learners", default="arena,sb3", help="arena, sb3 or both (default arena,sb3)")
    ap.add_argument("--cap-steps", type=int, default=409_600, help="env steps per run at most (default 409600)")
    ap.add_argument("--eval-every", type=int, default=20_480,
                    help="env steps between evaluations, a multiple of 32 (default 20480)")
    ap.add_argument("--quick", action="store_true", help="seed 1, like for like only, cap 81920 steps")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"JSON lines, one per run (default {DEFAULT_OUT})")
    ap.add_argument("--from", dest="source", type=Path, help="render the section from this file; train nothing")
    args = ap.parse_args()
    if args.source:
        header, runs = read_runs(args.source)
        body = render(header, runs)
        print(body)
        write_section("train", body)
        return
    seeds = [1] if args.quick else [int(s) for s in args.seeds.split(",")]
    pairings = ["like"] if args.quick else args.pairings.split(",")
    cap = 81_920 if args.quick else args.cap_steps
    learners = args.learners.split(",")
    if args.eval_every % 32 or cap % args.eval_every or set(pairings) - set(PAIRINGS) or set(learners) - set(LEARNERS):
        ap.error("--eval-every must be a multiple of 32 and --cap-steps of --eval-every; pairings: like, best; "
                 "learners: arena, sb3")
    configure_torch_for_cpu(1)
    header = {"kind": "start", "command": " ".join(["python", "bench/train.py", *sys.argv[1:]]),
              "load": round(os.getloadavg()[0], 2), "eval_every": args.eval_every,
              "started": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime())}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with args.out.open("a") as f:
        f.write(json.dumps(header) + "\n")
    runs = []
    for pairing in pairings:  # like for like first, all seeds: the pairing the target is judged on
        for learner, run in (("arena", arena_run), ("sb3", sb3_run)):
            for seed in seeds if learner in learners else ():
                row = {"pairing": pairing, "learner": learner, "seed": seed, "cap": cap,
                       **run(pairing, seed, cap, args.eval_every)}
                runs.append(row)
                with args.out.open("a") as f:
                    f.write(json.dumps(row) + "\n")
    body = render(header, runs)
    print(body)
    write_section("train", body)


if __name__ == "__main__":
    main()
