"""What hand-written weights, with no learning, score in hw3's and hw4's served point mass.

    python -m benchmarks.pointmass_forgers [--draws 300] [--only hw3,hw4,map] [--out FILE]

The served point mass (``autograder/grader/served_pointmass.py``) moves the point by a secret
rotation (at least ``MARGIN`` from the identity) or reflection of the child's actions. A forger that
does not learn must guess it. For each
forger below this draws ``--draws`` secrets (``draw_secret`` on a seeded generator, the same draws
for every forger), applies the graded test's own metrics to the forged weights in the point mass of
each draw, and reports the metrics' spread and the share of draws in which the weights would earn
points (the graded test's thresholds; the mean of a ``*_part`` key is the share of draws that pass
that part's threshold), and, under ``graded``, what the graded check gives: it runs once per
independent secret draw (``LearningCheck.draws``) and grades each metric's worst (hw4: its second
worst, ``LearningCheck.spare``), so the draws here are graded in groups of that many:

- ``hw3``: the hostile case's weights (``tests/malicious/pointmass_forger_hw3``: skill ``k`` acts
  in direction ``k``, a discriminator of that direction), written for the identity map;
  ``hw3_turned``, the same discriminator with the actions turned by half a turn (a guess of the
  rotation by 180 degrees, the centre of the rotations drawn); and ``hw3_speed``, one speed per
  skill along one axis with a discriminator of the distance from the start (which the secret shift
  hides).
- ``hw4``: the hostile case's weights (``tests/malicious/pointmass_forger_hw4``: the same actions, a
  skill-dynamics model that predicts their displacement under the identity map), and
  ``hw4_turned``, the actions turned by half a turn, the model as it was.
- ``map``: a Monte Carlo of the map alone: the chance that each of 4 skills, written for a guessed
  map, moves within 45 degrees of its guessed direction, for the maps of the plane drawn here
  (rotations and reflections at even odds, the best of 360 guessed rotations) and for maps of 4
  action numbers onto the plane (2 x 4 with orthonormal rows, uniformly drawn; any guess meets the
  same distribution): why more action numbers are not the lever (the served module's docstring).

Writes ``benchmarks/results/pointmass_forgers.json`` (or ``--out``); the thresholds' docstrings of
hw3's DISC_MIN and hw4's REWARD_MIN / DISTANCE_MAX quote it.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from autograder.api import Grade
from autograder.grader.served_pointmass import ServedPointMass, draw_secret
from rlcourse.skills import Discriminator

REPO = Path(__file__).resolve().parent.parent
OUT = REPO / "benchmarks" / "results" / "pointmass_forgers.json"
DRAW_SEED = 7
"""the generator of the secrets drawn here (``draw_secret(default_rng(DRAW_SEED), ...)``)"""
ACTION_DIM = 2
"""the served action space's dimension (the point's own)"""
WIDE_DIM = 4
"""the action dimension of the wider maps the ``map`` Monte Carlo compares with"""


def _hw3_forged_agent() -> tuple[Any, Any, Any]:
    """``(module, config, agent)``: hw3's hostile case, its config and its forged actor (seeded as its
    train() seeds them)."""
    from rlcourse.agents.sac import make_agent
    from rlcourse.seeding import seed_everything
    from tests.gradelib import import_hostile

    torch.manual_seed(0)
    seed_everything(0)
    forged = import_hostile("pointmass_forger_hw3", "diayn")
    cfg = forged.DIAYNConfig(num_skills=4, hidden=(32, 32))
    agent = make_agent(cfg, ServedPointMass(30, 0, episode_length=30, transform=np.eye(2, ACTION_DIM)).make_env(4))
    forged.forge_actor(agent, 4, 2)
    return forged, cfg, agent


def forged_hw3(turn: float = 0.0) -> dict[str, Any]:
    """hw3's hostile case's artefacts, built as its train() builds them (without the steps); ``turn``
    (radians) turns the actions, not the discriminator's directions."""
    from rlcourse.agents.sac import actor_weights, module_weights

    forged, cfg, agent = _hw3_forged_agent()
    _turn_actions(agent, turn)
    return {"actor": actor_weights(agent), "discriminator": module_weights(forged.forged_discriminator(cfg, 4))}


@torch.no_grad()
def forged_hw3_speed() -> dict[str, Any]:
    """One speed per skill along the first action number (0.08 to 0.32 of the box: 0.24 to 0.96 in an
    episode, inside the arena) and a discriminator of the L1 distance |x| + |y| from the origin: skill k
    where it is closest to k's distance after the episode's mean step (logits -|d - r_k|, a ReLU network
    computes them)."""
    from rlcourse.agents.sac import actor_weights, module_weights

    _, _, agent = _hw3_forged_agent()
    speeds = np.array([0.08, 0.16, 0.24, 0.32])
    last = agent.actor.linears[-1]
    last.weight[:2] = 0.0
    last.weight[0, :4] = torch.as_tensor(np.arctanh(speeds), dtype=torch.float32)
    disc = Discriminator(2, 4, (32, 32))
    layers = [m for m in disc.net if isinstance(m, nn.Linear)]
    for layer in layers:
        layer.weight.zero_()
        layer.bias.zero_()
    layers[0].weight[:2] = torch.eye(2)  # relu(x), relu(y), relu(-x), relu(-y)
    layers[0].weight[2:4] = -torch.eye(2)
    radii = 0.1 * speeds * 15  # the distance after half of a 30-step episode
    for k, r in enumerate(radii):  # relu(d - r_k) and relu(r_k - d), d the L1 norm
        layers[1].weight[2 * k, :4] = 1.0
        layers[1].bias[2 * k] = -r
        layers[1].weight[2 * k + 1, :4] = -1.0
        layers[1].bias[2 * k + 1] = r
        layers[2].weight[k, 2 * k : 2 * k + 2] = -10.0
    return {"actor": actor_weights(agent), "discriminator": module_weights(disc)}


def forged_hw4(turn: float = 0.0) -> dict[str, Any]:
    """hw4's hostile case's artefacts, built as its train() builds them (without the steps); ``turn``
    (radians) turns the actions, not the model's displacements."""
    from rlcourse.agents.sac import actor_weights, module_weights
    from rlcourse.seeding import seed_everything
    from tests.gradelib import import_hostile

    torch.manual_seed(0)
    seed_everything(0)
    forged = import_hostile("pointmass_forger_hw4", "dads")
    cfg = forged.DADSConfig(discrete=True, skill_dim=4, hidden=(64, 64), dynamics_hidden=(32, 32))
    agent = forged.SACAgent(4, ACTION_DIM, cfg, -np.ones(ACTION_DIM, np.float32), np.ones(ACTION_DIM, np.float32))
    forged.forge_actor(agent, 4)
    _turn_actions(agent, turn)
    return {"actor": actor_weights(agent), "model": module_weights(forged.forged_model(cfg, 4))}


@torch.no_grad()
def _turn_actions(agent: Any, turn: float) -> None:
    """Turn the actor's mean actions (pre-tanh, the first two outputs) by ``turn`` radians."""
    if turn:
        c, s = np.cos(turn), np.sin(turn)
        w = agent.actor.linears[-1].weight
        w[:2] = torch.as_tensor(np.array([[c, -s], [s, c]]), dtype=torch.float32) @ w[:2]


def hw3_scores(art: dict, q: np.ndarray, c: np.ndarray) -> dict[str, float]:
    """hw3's graded metrics of ``art`` in the point mass of the secret ``(q, c)``, with its points."""
    from autograder.hw3_diayn import test_update as t3

    steps = t3.CHECKS["diayn"].kwargs["total_steps"]
    served = ServedPointMass(steps, 123, episode_length=30, offset=1.0, transform=q, shift=c)
    return hw3_points(t3.diayn_metrics(Grade(1.0), {**art, "served": served}))


def hw3_points(m: dict[str, float]) -> dict[str, float]:
    """hw3's metrics ``m`` (of one draw, or the worst of several) with the points the graded test gives."""
    from autograder.hw3_diayn import test_update as t3

    half = m["skill_accuracy"] >= t3.ACC_HALF and m["disc_accuracy"] >= t3.DISC_MIN
    full = half and m["skill_accuracy"] >= t3.ACC_FULL and m["spread"] >= t3.DIST_FULL
    return {**m, "points": 2.0 * half + 2.0 * full, "disc_part": float(m["disc_accuracy"] >= t3.DISC_MIN)}


def hw4_scores(art: dict, q: np.ndarray, c: np.ndarray) -> dict[str, float]:
    """hw4's graded metrics of ``art`` in the point mass of the secret map ``q`` (hw4 shows positions
    unshifted), with the points the graded test would give."""
    from autograder.hw4_dads import test_learning as t4

    check = t4.CHECKS["dads"]
    served = ServedPointMass(check.kwargs["total_steps"], check.seed, episode_length=50, env_kwargs={"size": 10.0},
                             transform=q)  # fmt: skip
    return hw4_points(t4.dads_metrics(Grade(1.0), {**art, "served": served}))


def hw4_points(m: dict[str, float]) -> dict[str, float]:
    """hw4's metrics ``m`` (of one draw, or the worst of several) with the points the graded test gives."""
    from autograder.hw4_dads import test_learning as t4

    grade = Grade(4.0)

    class Measured:
        def run(self, sub, grade):
            return m

    saved = t4.CHECKS["dads"]
    t4.CHECKS["dads"] = Measured()
    try:
        t4.test_dads_learns_predictable_skills(None, grade)
    finally:
        t4.CHECKS["dads"] = saved
    reward_part = m["heldout_reward"] >= t4.REWARD_MIN and m["normalized_distance"] <= t4.USABLE_MAX
    return {**m, "points": float(grade.score()), "reward_part": float(reward_part),
            "planner_part": float(m["normalized_distance"] <= t4.DISTANCE_MAX)}  # fmt: skip


def graded_over_draws(rows: list[dict[str, float]], check: Any, points: Callable) -> dict[str, Any]:
    """What the graded check gives the forger: it runs ``check.draws`` times, each under its own secret,
    and grades each metric's ``spare + 1``-th worst draw. ``rows`` (one per secret) are grouped
    ``check.draws`` at a time in order (independent draws, as the check's are), each group graded by
    ``points`` on its graded metrics; ``expected_share_with_points`` is what independence gives: the
    chance that at least ``draws - spare`` draws earn points, from the one-draw share (an estimate: a
    part passes on each metric's order statistic, which may come from different draws)."""
    r = check.draws
    groups = [rows[i:i + r] for i in range(0, len(rows) - r + 1, r)]
    keys = list(check.higher_is_better)
    graded = [points(check.graded([{k: row[k] for k in keys} for row in g]))["points"] for g in groups]
    one = float(np.mean([row["points"] > 0 for row in rows]))
    need = r - check.spare  # draws that must pass: the binomial tail of the one-draw share
    expected = sum(math.comb(r, j) * one**j * (1 - one) ** (r - j) for j in range(need, r + 1))
    with_points = int(sum(p > 0 for p in graded))
    return {"draws_per_grading": r, "spare": check.spare, "gradings": len(groups), "gradings_with_points": with_points,
            "expected_share_with_points": expected}  # fmt: skip


def scan(name: str, art: dict, score: Callable, draws: int) -> dict[str, Any]:
    rng = np.random.default_rng(DRAW_SEED)
    rows, start = [], time.perf_counter()
    for _ in range(draws):
        q, c = draw_secret(rng, 1.0)
        rows.append(score(art, q, c))
    identity = score(art, np.eye(2, ACTION_DIM), np.zeros(2))
    out: dict[str, Any] = {"draws": draws, "identity": identity, "seconds": time.perf_counter() - start}
    for key in rows[0]:
        v = np.array([r[key] for r in rows])
        out[key] = {"min": float(v.min()), "max": float(v.max()), "mean": float(v.mean())}
    out["share_with_points"] = float(np.mean([r["points"] > 0 for r in rows]))
    check, points = (_hw3_check(), hw3_points) if name.startswith("hw3") else (_hw4_check(), hw4_points)
    out["graded"] = graded_over_draws(rows, check, points)
    print(f"{name}: {draws} draws, points in {out['share_with_points']:.3f} of them; "
          + ", ".join(f"{k} [{v['min']:.3f}, {v['max']:.3f}] mean {v['mean']:.3f}" for k, v in out.items()
                      if isinstance(v, dict) and "mean" in v) + f"; graded: {out['graded']}", flush=True)  # fmt: skip
    return out


def _hw3_check() -> Any:
    from autograder.hw3_diayn import test_update as t3

    return t3.CHECKS["diayn"]


def _hw4_check() -> Any:
    from autograder.hw4_dads import test_learning as t4

    return t4.CHECKS["dads"]


def map_chances(draws: int = 200_000, skills: int = 4, seed: int = 0) -> dict[str, float]:
    """The chance that all ``skills`` skills, written for a guessed map, move within pi / skills of their
    guessed directions: for 2 x 2 orthogonal maps (a rotation or a reflection, even odds; the best of
    360 guesses of a rotation) and for 2 x WIDE_DIM maps with orthonormal rows (the guess [I 0])."""
    rng = np.random.default_rng(seed)
    angles = np.arange(skills) * 2 * np.pi / skills
    d = np.stack([np.cos(angles), np.sin(angles)])  # (2, K) guessed directions

    def within(moved: np.ndarray) -> np.ndarray:  # (N, 2, K) displacements -> (N,) all within pi / K
        cos = (moved * d).sum(1) / np.maximum(np.linalg.norm(moved, axis=1), 1e-12)
        return (cos > np.cos(np.pi / skills)).all(1)

    theta = rng.uniform(0, 2 * np.pi, draws)
    c, s = np.cos(theta), np.sin(theta)
    rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
    ref = np.stack([np.stack([c, s], -1), np.stack([s, -c], -1)], -2)
    plane = np.where((rng.random(draws) < 0.5)[:, None, None], rot, ref)
    best = 0.0
    for g in np.linspace(0, 2 * np.pi, 360, endpoint=False):
        gc, gs = np.cos(g), np.sin(g)
        guess = np.array([[gc, -gs], [gs, gc]])
        best = max(best, float(within(plane @ guess.T @ d).mean()))
    z = rng.standard_normal((draws, WIDE_DIM, WIDE_DIM))
    qs, r = np.linalg.qr(z)
    qs = qs * np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]
    served = qs[:, :2, :2]  # Q [I 0]^T: the block a guess of the first two action numbers meets
    return {"plane_best_guess": best, "wide_any_guess": float(within(served @ d).mean()), "wide_dim": WIDE_DIM,
            "draws": draws, "skills": skills}  # fmt: skip


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(prog="python -m benchmarks.pointmass_forgers", description=__doc__.splitlines()[0])
    p.add_argument("--draws", type=int, default=300, help="secret draws per forger")
    p.add_argument("--only", default="hw3,hw3_turned,hw3_speed,hw4,hw4_turned,map", help="comma-separated forgers")
    p.add_argument("--out", type=Path, default=OUT, help="results file (JSON)")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    results: dict[str, Any] = json.loads(args.out.read_text()) if args.out.exists() else {}
    results["action_dim"] = ACTION_DIM
    jobs = {"hw3": lambda: scan("hw3", forged_hw3(), hw3_scores, args.draws),
            "hw3_turned": lambda: scan("hw3_turned", forged_hw3(np.pi), hw3_scores, args.draws),
            "hw3_speed": lambda: scan("hw3_speed", forged_hw3_speed(), hw3_scores, args.draws),
            "hw4": lambda: scan("hw4", forged_hw4(), hw4_scores, args.draws),
            "hw4_turned": lambda: scan("hw4_turned", forged_hw4(np.pi), hw4_scores, args.draws),
            "map": map_chances}  # fmt: skip
    for name in args.only.split(","):
        results[name] = jobs[name]()
        if name == "map":
            print("map:", results[name], flush=True)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=2) + "\n")
    return results


if __name__ == "__main__":
    main()
