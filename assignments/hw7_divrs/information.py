"""Theorem 3.1 measured exactly: what the skills' index says about position, value and shadows (Part 4).

In the shadow grid every quantity of the theorem is a finite table. A skill's *visitation*
``d_z(s)`` is its exact state distribution at a uniformly random step ``t in 1..T`` of its episode
(the "skill index active at a given time step" of Theorem 3.1), so the joint distribution of the
skill and any function ``u(s)`` of the state is

    p(z, u) = p(z) * sum_{s : u(s) = u} d_z(s),

and ``I(Z; U)`` follows from that table. With ``u`` the position, the value of the coverage policy
on the source tasks (states with equal value vectors are one outcome) or the shadow setting, this
gives ``mi_position``, ``mi_value`` and ``mi_shadows`` of the experiment. Theorem 3.1 predicts
``I(V; Z_DIVRS) > I(V; Z_DIAYN)`` when DIAYN's skills spend some of their information on the shadows
(Assumption B.3).

Two more numbers describe what the skills are good for:

- ``zero_shot_reach``: for every cell other than the start, the probability that the best skill
  for it enters that cell within T steps (the sparse goal-reaching task of Sec. 4.1.3 solved by
  picking one skill, no learning), averaged over the 24 cells;
- ``skills_stay_put``: how many skills never leave the start cell with probability at least 1/2
  (Fig. 8a: most DIAYN skills "never leave the initial position").

You implement: ``mutual_information`` and ``skill_feature_joint``. The rest is given.
"""

from __future__ import annotations

import numpy as np

from rlcourse.envs.shadow_grid import (
    N_CELLS,
    N_SHADOWS,
    START_POS,
    cell_index,
    state_table,
    states_per_cell,
)

# ---------------------------------------------------------------------------------------------
# what you implement


def mutual_information(joint: np.ndarray) -> float:
    """``I(X; Y) = sum_{x, y} p(x, y) log [p(x, y) / (p(x) p(y))]`` in nats, from a joint table.

    Args:
        joint: ``(n_x, n_y)`` non-negative float array summing to 1 (rows: skills, columns: outcomes).

    Returns:
        A float >= 0. Cells with ``p(x, y) = 0`` contribute 0 (``0 log 0 = 0``); do not take logs of them.
    """
    joint = np.asarray(joint, dtype=np.float64)
    if joint.ndim != 2 or (joint < 0).any() or not np.isclose(joint.sum(), 1.0):
        raise ValueError("joint must be a 2-D table of probabilities summing to 1")
    raise NotImplementedError(
        "TODO(student): marginals by summing rows and columns; sum over cells with p > 0 of p log(p / (px py))"
    )


def skill_feature_joint(visit: np.ndarray, prior: np.ndarray, labels: np.ndarray, n_labels: int) -> np.ndarray:
    """The joint ``p(z, u) = p(z) sum_{s : labels[s] = u} d_z(s)`` of the skill and a state feature.

    Args:
        visit: ``(K, S)`` float visitations ``d_z(s)``, each row summing to 1.
        prior: ``(K,)`` float ``p(z)``.
        labels: ``(S,)`` int in ``0..n_labels - 1``, the outcome ``u(s)`` of every state.
        n_labels: number of outcomes.

    Returns:
        ``(K, n_labels)`` float joint probabilities (summing to 1).
    """
    visit, prior, labels = np.asarray(visit, dtype=np.float64), np.asarray(prior, dtype=np.float64), np.asarray(labels)
    if visit.ndim != 2 or labels.shape != (visit.shape[1],) or prior.shape != (visit.shape[0],):
        raise ValueError(f"visit (K, S), prior (K,) and labels (S,) do not fit: {visit.shape}, {prior.shape}, "
                         f"{labels.shape}")
    raise NotImplementedError(
        "TODO(student): add each state's visitation into its label's column (np.add.at or a one-hot matmul), times "
        "p(z)"
    )


# ---------------------------------------------------------------------------------------------
# ---- given: do not edit below ----


def visitation(occupancy: np.ndarray) -> np.ndarray:
    """``(K, S)``: the state distribution at a uniformly random step ``1..T`` (steps 0 is the shared start)."""
    return occupancy[:, 1:].mean(axis=1)


def position_labels(levels: int) -> np.ndarray:
    """``(S,)`` the cell number (0..24) of every state."""
    return np.repeat(np.arange(N_CELLS), states_per_cell(levels))


def shadow_labels(levels: int) -> np.ndarray:
    """``(S,)`` the shadow setting (0..levels**4 - 1) of every state."""
    return np.arange(N_CELLS * 4 * levels**N_SHADOWS) % levels**N_SHADOWS


def value_labels(values: np.ndarray, decimals: int = 9) -> tuple[np.ndarray, int]:
    """``((S,), n)``: states grouped by their vector of source-task values (``values`` is ``(n_tasks, S)``).

    Values are rounded to ``decimals`` so that states with equal values (up to float error) are one outcome.
    """
    _, labels = np.unique(np.round(values.T, decimals), axis=0, return_inverse=True)
    labels = labels.ravel()
    return labels, int(labels.max()) + 1


def reach_probabilities(next_state: np.ndarray, policy: np.ndarray, start: int, levels: int) -> np.ndarray:
    """``(K, 25)``: the probability that skill z enters each cell within its T steps (exact).

    For each target cell the cell is made absorbing: the mass that enters it is counted and removed.
    """
    k, horizon, s, _ = policy.shape
    cell = position_labels(levels)
    out = np.zeros((k, N_CELLS))
    index = (np.arange(k)[:, None, None] * s + next_state[None]).ravel()
    for g in range(N_CELLS):
        rho = np.zeros((k, s))
        rho[:, start] = 1.0
        if cell[start] == g:
            out[:, g] = 1.0
            continue
        inside = cell == g
        for t in range(horizon):
            flow = rho[:, :, None] * policy[:, t]
            rho = np.bincount(index, weights=flow.ravel(), minlength=k * s).reshape(k, s)
            out[:, g] += rho[:, inside].sum(axis=1)
            rho[:, inside] = 0.0
    return out


def stay_probabilities(next_state: np.ndarray, policy: np.ndarray, start: int, levels: int) -> np.ndarray:
    """``(K,)``: the probability that skill z never leaves the start cell in its T steps."""
    k, horizon, s, _ = policy.shape
    cell = position_labels(levels)
    home = cell == cell[start]
    rho = np.zeros((k, s))
    rho[:, start] = 1.0
    index = (np.arange(k)[:, None, None] * s + next_state[None]).ravel()
    for t in range(horizon):
        flow = rho[:, :, None] * policy[:, t]
        rho = np.bincount(index, weights=flow.ravel(), minlength=k * s).reshape(k, s)
        rho[:, ~home] = 0.0
    return rho.sum(axis=1)


def measure(
    policy: np.ndarray, occupancy: np.ndarray, next_state: np.ndarray, start: int, levels: int, values: np.ndarray
) -> dict:
    """Every number of the experiment for one set of skills (uniform prior).

    ``values`` is ``(n_tasks, S)``, the coverage policy's exact values on the source tasks.
    """
    k = policy.shape[0]
    prior = np.full(k, 1.0 / k)
    visit = visitation(occupancy)
    v_labels, n_v = value_labels(values)
    reach = reach_probabilities(next_state, policy, start, levels)
    others = np.arange(N_CELLS) != int(cell_index(*START_POS))
    stay = stay_probabilities(next_state, policy, start, levels)
    return {
        "mi_position": mutual_information(skill_feature_joint(visit, prior, position_labels(levels), N_CELLS)),
        "mi_value": mutual_information(skill_feature_joint(visit, prior, v_labels, n_v)),
        "mi_shadows": mutual_information(skill_feature_joint(visit, prior, shadow_labels(levels), levels**N_SHADOWS)),
        "mi_state": mutual_information(visit * prior[:, None]),
        "zero_shot_reach": float(reach[:, others].max(axis=0).mean()),
        "skills_stay_put": int((stay >= 0.5).sum()),
        "stay_probability": stay,
        "reach": reach,
    }


def state_of_cells(levels: int) -> np.ndarray:
    """``(S, 2)`` the (x, y) of every state (for plots)."""
    return state_table(levels)[:, :2]
