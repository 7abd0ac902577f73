"""The course's SAC + HER against Stable-Baselines3's SAC + HerReplayBuffer on GoalReacher-v0.

Both learners get the same environment, the same budget and the same hyperparameters (future
strategy, k = 4, gamma 0.98, learning rate 1e-3, tau 0.02, batch 256, two hidden layers of 256,
500 random steps first, one update per step), and are evaluated the same way: 100 episodes of
the deterministic policy with fresh goals, success measured at the last step. Reported: the
environment steps at which each first reaches 90% success, the training wall-clock and CPU time
(evaluation excluded) for the whole budget, and their ratios. The two learners run one after the
other, so on a shared machine compare the CPU times; wall-clock is only fair on an idle one.

    pip install -r benchmarks/requirements-sb3.txt
    python -m benchmarks.her_vs_sb3 --steps 10000 --seed 0

Stable-Baselines3 is a benchmark-only dependency, not a course requirement.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from solutions.hw6_her.sac_her import ReacherHERConfig, make_env
from solutions.hw6_her.sac_her import train as train_reference


def _steps_to(steps: list[int], success: list[float], level: float = 0.9) -> int | None:
    return next((int(s) for s, v in zip(steps, success) if v >= level), None)


def _sb3_success(model, threshold: float, episodes: int, seed: int) -> float:
    envs = [make_env(threshold) for _ in range(episodes)]
    obs = [env.reset(seed=seed + i)[0] for i, env in enumerate(envs)]
    success = np.zeros(episodes, dtype=bool)
    for _ in range(envs[0].spec.max_episode_steps):
        batch = {k: np.stack([o[k] for o in obs]) for k in obs[0]}
        actions, _ = model.predict(batch, deterministic=True)
        for i, (env, a) in enumerate(zip(envs, actions)):
            obs[i], _, _, _, info = env.step(a)
            success[i] = bool(info["is_success"])
    return float(success.mean())


def run_sb3(config: ReacherHERConfig) -> dict:
    """SB3 SAC with its HerReplayBuffer, evaluated like the reference every ``eval_every`` steps."""
    import torch
    from stable_baselines3 import SAC, HerReplayBuffer
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(1)
    env = make_env(config.distance_threshold)
    model = SAC(
        "MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": config.relabel_ratio, "goal_selection_strategy": config.strategy},
        learning_rate=config.lr, buffer_size=config.buffer_size, learning_starts=config.learning_starts,
        batch_size=config.batch_size, tau=config.tau, gamma=config.gamma, train_freq=1,
        gradient_steps=config.updates_per_step, policy_kwargs={"net_arch": list(config.hidden)},
        seed=config.seed, device="cpu", verbose=0,
    )
    curve = {"eval_steps": [], "eval_success": [], "eval_seconds": [], "eval_cpu_seconds": []}
    eval_seed = config.seed + 1_000_000

    class Evaluate(BaseCallback):
        def _on_training_start(self) -> None:
            self.train_seconds, self.start = 0.0, time.perf_counter()
            self.train_cpu, self.start_cpu = 0.0, time.process_time()

        def _on_step(self) -> bool:
            if self.num_timesteps % config.eval_every == 0:
                self.train_seconds += time.perf_counter() - self.start
                self.train_cpu += time.process_time() - self.start_cpu
                curve["eval_steps"].append(self.num_timesteps)
                curve["eval_success"].append(_sb3_success(self.model, config.distance_threshold,
                                                          config.eval_episodes, eval_seed))
                curve["eval_seconds"].append(self.train_seconds)
                curve["eval_cpu_seconds"].append(self.train_cpu)
                self.start, self.start_cpu = time.perf_counter(), time.process_time()
            return True

    model.learn(total_timesteps=config.total_steps, callback=Evaluate())
    return {"success_rate": curve["eval_success"][-1], "train_seconds": curve["eval_seconds"][-1],
            "train_cpu_seconds": curve["eval_cpu_seconds"][-1], **curve}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.her_vs_sb3", description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10_000, help="environment steps per learner")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("runs/her_vs_sb3"), help="where to write results.json")
    args = parser.parse_args(argv or [])
    import stable_baselines3  # noqa: F401  (fail early, before the reference run, when it is missing)

    config = ReacherHERConfig(seed=args.seed, total_steps=args.steps)
    out = train_reference(config)
    ref = {"eval_steps": out["curve"]["step"], "eval_success": out["curve"]["success"],
           "success_rate": out["success_rate"], "train_seconds": out["train_seconds"],
           "train_cpu_seconds": out["train_cpu_seconds"]}  # fmt: skip
    sb3 = run_sb3(config)
    ref_steps, sb3_steps = _steps_to(ref["eval_steps"], ref["eval_success"]), _steps_to(sb3["eval_steps"],
                                                                                          sb3["eval_success"])
    figures = {
        "steps": args.steps,
        "seed": args.seed,
        "reference_steps_to_0.9": ref_steps,
        "sb3_steps_to_0.9": sb3_steps,
        "steps_ratio_reference_over_sb3": (ref_steps / sb3_steps) if ref_steps and sb3_steps else None,
        "reference_train_seconds": ref["train_seconds"],
        "sb3_train_seconds": sb3["train_seconds"],
        "wall_clock_ratio_reference_over_sb3": ref["train_seconds"] / sb3["train_seconds"],
        "reference_train_cpu_seconds": ref["train_cpu_seconds"],
        "sb3_train_cpu_seconds": sb3["train_cpu_seconds"],
        "cpu_time_ratio_reference_over_sb3": ref["train_cpu_seconds"] / sb3["train_cpu_seconds"],
        "reference_final_success": ref["success_rate"],
        "sb3_final_success": sb3["success_rate"],
        "reference_curve": ref["eval_success"],
        "sb3_curve": sb3["eval_success"],
        "evaluation": "100 fresh goals each, deterministic policy, success at the last step",
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps(figures, indent=2) + "\n")
    return figures


if __name__ == "__main__":
    import sys

    print(json.dumps(main(sys.argv[1:]), indent=2))
