"""Planning with options in four-rooms: option models and SMDP value iteration (Part 1).

An option ``o = (I, pi, beta)`` (Sutton, Precup & Singh, 1999) can start in its initiation set
``I``, then acts with ``pi`` and ends in each state ``s'`` it enters with probability
``beta(s')``. For planning, an option is summarised by its *model*:

- ``R_o(s) = E[r_1 + gamma r_2 + ... + gamma^{k-1} r_k]``, the discounted reward until it ends
  after ``k`` steps, and
- ``M_o(s, x) = sum_k gamma^k Pr(o ends in x after k steps | started in s)``, the discounted
  distribution of where it ends (SPS'99, Eq. 8-9).

Both satisfy one-step Bellman equations, so they are linear solves. With the models the optimal
values over a set of options ``O`` obey the SMDP Bellman optimality equation

``V(s) = max_{o in O, s in I_o} [R_o(s) + sum_x M_o(s, x) V(x)]``

(SPS'99, Eq. 12), solved by value iteration that jumps whole options at a time. A primitive action
``a`` is the option with ``pi = a`` and ``beta = 1``: ``R_a(s) = r(s, a)``, ``M_a(s, .) = gamma P(. | s, a)``.

Run ``python -m assignments.hw5_option_critic.experiment planning`` for the figure of the slides.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from rlcourse.envs.four_rooms import (
    CELL_OF_STATE,
    EAST_HALLWAY,
    HALLWAYS,
    N_ACTIONS,
    N_STATES,
    NEIGHBOURS,
    OUTCOME_DIRECTIONS,  # noqa: F401  (for transition_kernel)
    ROOM_OF_STATE,
)


@dataclass
class PlanningConfig:
    """SMDP value iteration in four-rooms with primitive actions and with the eight hallway options."""

    seed: int = 0
    """unused (planning is deterministic); kept so every experiment takes --seed"""
    gamma: float = 0.99
    """discount factor"""
    fail_prob: float = 1.0 / 3.0
    """probability that a primitive action moves in one of the other three directions"""
    goal: int = EAST_HALLWAY
    """goal state (terminal, +1 on entering it); the hallway options reach it only if it is a hallway"""
    tol: float = 1e-8
    """value iteration stops when no value changes by more than this"""
    max_iterations: int = 10_000
    """value iteration gives up after this many sweeps"""


# ---------------------------------------------------------------- the math you implement


def transition_kernel(fail_prob: float = 1.0 / 3.0) -> np.ndarray:
    """The four-rooms dynamics as a table ``P[a, s, s'] = Pr(s' | s, a)``.

    The chosen direction with probability ``1 - fail_prob``; each of the *other three* directions
    with probability ``fail_prob / 3``; a move into a wall stays put. ``NEIGHBOURS[s, d]`` is the state
    one cell away from ``s`` in direction ``d`` (``s`` itself at a wall) and ``OUTCOME_DIRECTIONS[a]``
    lists ``a`` first and then the three other directions.

    Args:
        fail_prob: the probability that an action moves in another direction.

    Returns:
        ``(4, 104, 104)`` float, each ``P[a, s]`` a distribution.
    """
    if not 0.0 <= fail_prob <= 1.0:
        raise ValueError(f"fail_prob must be in [0, 1], got {fail_prob}")
    raise NotImplementedError(
        "TODO(student): for each a, s: add 1 - p to P[a, s, NEIGHBOURS[s, a]], p / 3 to NEIGHBOURS[s, d] for each "
        "other d"
    )


def option_model(
    kernel: np.ndarray, reward: np.ndarray, policy: np.ndarray, termination: np.ndarray, gamma: float
) -> tuple[np.ndarray, np.ndarray]:
    """The model ``(R_o, M_o)`` of a Markov option, by solving its Bellman equations (SPS'99, Eq. 8-9).

    With ``P_pi(s, s') = sum_a pi(a | s) P(s' | s, a)`` and ``r_pi(s) = sum_a pi(a | s) r(s, a)``:

    ``R_o(s) = r_pi(s) + gamma * sum_s' P_pi(s, s') (1 - beta(s')) R_o(s')``
    ``M_o(s, x) = gamma * sum_s' P_pi(s, s') [beta(s') 1{s' = x} + (1 - beta(s')) M_o(s', x)]``

    Both are linear: ``R_o = (I - gamma P_pi diag(1 - beta))^{-1} r_pi`` and
    ``M_o = (I - gamma P_pi diag(1 - beta))^{-1} gamma P_pi diag(beta)``.

    Args:
        kernel: ``(A, S, S)`` float ``P[a, s, s']``.
        reward: ``(A, S)`` float expected reward ``r(s, a)`` of one step.
        policy: ``(S, A)`` float ``pi(a | s)``.
        termination: ``(S,)`` float ``beta(s)`` in [0, 1] (1 at terminal states of the task).
        gamma: discount factor in [0, 1).

    Returns:
        ``R`` ``(S,)`` float and ``M`` ``(S, S)`` float.
    """
    n_a, n_s, _ = kernel.shape
    if reward.shape != (n_a, n_s) or policy.shape != (n_s, n_a) or termination.shape != (n_s,):
        raise ValueError(f"shapes do not fit kernel {kernel.shape}: reward {reward.shape}, policy {policy.shape}, "
                         f"termination {termination.shape}")
    raise NotImplementedError(
        "TODO(student): P_pi = sum_a pi P_a, r_pi = sum_a pi r; solve with I - gamma P_pi diag(1 - beta) for both"
    )


def smdp_value_iteration(
    rewards: np.ndarray,
    models: np.ndarray,
    available: np.ndarray,
    terminal: np.ndarray,
    tol: float = 1e-8,
    max_iterations: int = 10_000,
) -> tuple[np.ndarray, int, np.ndarray]:
    """Synchronous value iteration on the SMDP of a set of options (SPS'99, Eq. 12).

    Starting from ``V_0 = 0``, each sweep computes, for every state at once,
    ``V_{k+1}(s) = max_{o: available[o, s]} [R_o(s) + sum_x M_o(s, x) V_k(x)]`` and keeps
    ``V(s) = 0`` at terminal states and at states where no option is available. It stops after the
    first sweep ``k`` with ``max_s |V_k(s) - V_{k-1}(s)| <= tol`` (or after ``max_iterations``).

    Args:
        rewards: ``(K, S)`` float ``R_o(s)`` of ``K`` options.
        models: ``(K, S, S)`` float ``M_o(s, x)``.
        available: ``(K, S)`` bool, ``s`` in the initiation set of ``o``.
        terminal: ``(S,)`` bool terminal states.
        tol: stopping threshold on the largest change of a sweep.
        max_iterations: most sweeps.

    Returns:
        ``V`` ``(S,)`` float, the number of sweeps ``k`` made, and ``history`` ``(k + 1, S)`` float,
        ``V_0, ..., V_k``.
    """
    n_o, n_s = rewards.shape
    if models.shape != (n_o, n_s, n_s) or available.shape != (n_o, n_s) or terminal.shape != (n_s,):
        raise ValueError(f"shapes do not fit rewards {rewards.shape}: models {models.shape}, "
                         f"available {available.shape}, terminal {terminal.shape}")
    raise NotImplementedError(
        "TODO(student): Q = rewards + models @ V, -inf where unavailable; V = max over options (0 if none or "
        "terminal)"
    )


# ---- given: do not edit below ----


def step_reward(kernel: np.ndarray, goal: int) -> np.ndarray:
    """``r(s, a) = Pr(s' = goal | s, a)``: +1 on entering the goal, ``(A, S)``; 0 from the goal itself."""
    reward = kernel[:, :, goal].copy()
    reward[:, goal] = 0.0
    return reward


def hallway_options() -> dict[str, np.ndarray]:
    """The eight hand-designed hallway options of SPS'99 (Sec. 3, Fig. 2), two per room.

    Option ``(room, target)`` may start anywhere in the room and in the room's other hallway; it
    follows a shortest path (moves that would succeed without failure) within those cells to the
    target hallway and ends with probability 1 on reaching it or on leaving its initiation set.

    Returns:
        ``policy`` ``(8, S, A)`` deterministic policies, ``initiation`` ``(8, S)`` bool,
        ``termination`` ``(8, S)`` float and ``names``, a list like ``"room 0 -> north"``.
    """
    rooms_hallways = {
        room: [name for name, h in HALLWAYS.items() if room in set(ROOM_OF_STATE[NEIGHBOURS[h]])] for room in range(4)
    }
    policies, initiations, terminations, names = [], [], [], []
    for room in range(4):
        for target_name in rooms_hallways[room]:
            target = HALLWAYS[target_name]
            other = [HALLWAYS[h] for h in rooms_hallways[room] if h != target_name]
            inside = (ROOM_OF_STATE == room).copy()
            inside[other] = True
            # breadth-first search back from the target over the option's cells
            dist = np.full(N_STATES, np.inf)
            dist[target] = 0
            queue = deque([target])
            while queue:
                x = queue.popleft()
                for s in np.flatnonzero(inside | (np.arange(N_STATES) == target)):
                    if dist[s] == np.inf and x in NEIGHBOURS[s]:
                        dist[s] = dist[x] + 1
                        queue.append(s)
            policy = np.zeros((N_STATES, N_ACTIONS))
            for s in np.flatnonzero(inside):
                policy[s, int(np.argmin(dist[NEIGHBOURS[s]]))] = 1.0
            policy[~inside, 0] = 1.0  # never used: the option has ended outside its initiation set
            policies.append(policy)
            initiations.append(inside)
            terminations.append((~inside).astype(float))
            names.append(f"room {room} -> {target_name}")
    return {"policy": np.stack(policies), "initiation": np.stack(initiations),
            "termination": np.stack(terminations), "names": names}


def plan(config: PlanningConfig) -> dict[str, dict]:
    """Value iteration with the primitive actions and with the hallway options; returns both results.

    Each entry has ``values`` ``(S,)``, ``iterations`` and ``history`` ``(k + 1, S)``.
    """
    kernel = transition_kernel(config.fail_prob)
    reward = step_reward(kernel, config.goal)
    terminal = np.zeros(N_STATES, dtype=bool)
    terminal[config.goal] = True
    # primitive actions as one-step options: R_a = r(., a), M_a = gamma P_a
    primitive = (reward, config.gamma * kernel, np.ones((N_ACTIONS, N_STATES), dtype=bool))
    hallway = hallway_options()
    models = []
    for o in range(len(hallway["names"])):
        beta = np.maximum(hallway["termination"][o], terminal)  # every option stops at the goal
        models.append(option_model(kernel, reward, hallway["policy"][o], beta, config.gamma))
    options = (np.stack([m[0] for m in models]), np.stack([m[1] for m in models]), hallway["initiation"])
    results = {}
    for name, (rewards, transition_models, available) in (("primitive", primitive), ("options", options)):
        values, iterations, history = smdp_value_iteration(
            rewards, transition_models, available, terminal, config.tol, config.max_iterations
        )
        results[name] = {"values": values, "iterations": iterations, "history": history}
    return results


def value_grid(values: np.ndarray) -> np.ndarray:
    """``(13, 13)`` picture of state values, NaN on walls."""
    grid = np.full((13, 13), np.nan)
    grid[CELL_OF_STATE[:, 0], CELL_OF_STATE[:, 1]] = values
    return grid
