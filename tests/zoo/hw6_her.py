"""Buggy variants of hw6_her (hindsight relabelling, the goal-conditioned target)."""

from tests.zoo import Mutant

MUTANTS = [
    Mutant(
        "future_excludes_last_state", "her.py",
        old="return t + 1 + np.floor(rng.random(t.shape) * (length - t)).astype(np.int64)",
        new="return t + 1 + np.floor(rng.random(t.shape) * (length - t - 1)).astype(np.int64)",
        catches=["test_future_goals", "test_hindsight_goal_index"],
        why="off-by-one future index: t' in {t+1, ..., T-1}, the final achieved goal is never drawn",
    ),
    Mutant(
        "future_from_achieved_goal_not_next", "her.py",
        old="return t + 1 + np.floor(rng.random(t.shape) * (length - t)).astype(np.int64)",
        new="return t + np.floor(rng.random(t.shape) * (length - t)).astype(np.int64)",
        catches=["test_future_goals", "test_hindsight_goal_index"],
        why="goals from achieved_goal (ag_t .. ag_{T-1}) instead of the next achieved goal (ag_{t+1} .. ag_T)",
    ),
    Mutant(
        "final_is_second_to_last", "her.py",
        old="return length.copy()", new="return length - 1",
        catches=["test_final_goal_is_last_achieved", "test_hindsight_goal_index"],
        why="final goal taken as ag_{T-1}, the achieved goal at the start of the last transition",
    ),
    Mutant(
        "episode_includes_start_state", "her.py",
        old="return 1 + np.floor(rng.random(t.shape) * length).astype(np.int64)",
        new="return np.floor(rng.random(t.shape) * length).astype(np.int64)",
        catches=["test_episode_goals", "test_hindsight_goal_index"],
        why="episode goals from ag_0 .. ag_{T-1} instead of the states the transitions reach",
    ),
    Mutant(
        "stale_rewards", "her.py",
        old='out["reward"] = np.asarray(compute_reward(next_ag, goal, None), dtype=np.float32)',
        new='out["reward"] = np.asarray(batch["reward"], dtype=np.float32)',
        catches=["test_rewards_recomputed", "test_relabel_goals_rewards_and_batching"],
        why="the goal is relabelled but the stored reward (for the original goal) is kept",
    ),
    Mutant(
        "reward_for_original_goal", "her.py",
        old="compute_reward(next_ag, goal, None)", new='compute_reward(next_ag, batch["desired_goal"], None)',
        catches=["test_rewards_recomputed", "test_relabel_goals_rewards_and_batching"],
        why="relabelling the observation's goal but computing the reward for the old goal",
    ),
    Mutant(
        "reward_from_current_achieved_goal", "her.py",
        old='next_ag = batch["next_achieved_goal"]', new='next_ag = batch["achieved_goal"]',
        catches=["test_rewards_recomputed", "test_relabel_goals_rewards_and_batching"],
        why="reward r(ag_t, g') instead of r(ag_{t+1}, g'): the state before the action",
    ),
    Mutant(
        "stale_terminated", "her.py",
        old='out["terminated"] = np.asarray(compute_terminated(next_ag, goal, None), dtype=np.float32)',
        new='out["terminated"] = np.asarray(batch["terminated"], dtype=np.float32)',
        catches=["test_rewards_recomputed", "test_relabel_goals_rewards_and_batching"],
        why="reward recomputed but the termination flag kept from the original goal",
    ),
    Mutant(
        "relabel_everything", "her.py",
        old='goal = np.where(mask[:, None], new_goal, batch["desired_goal"])', new="goal = new_goal",
        catches=["test_relabel_goals_rewards_and_batching", "test_relabelled_fraction"],
        why="the mask is ignored: every transition gets a hindsight goal, the real goals are never replayed",
    ),
    Mutant(
        "never_relabel", "her.py",
        old="mask = rng.random(batch_size) < relabel_probability(k)", new="mask = np.zeros(batch_size, dtype=bool)",
        catches=["test_relabelled_fraction", "test_bitflip_learns_with_her"],
        why="the hindsight goals are drawn but never used: plain experience replay, bit flipping is not learned",
    ),
    Mutant(
        "relabel_probability_inverted", "her.py",
        old="return k / (k + 1)  # SOLUTION", new="return 1 / (k + 1)  # SOLUTION",
        catches=["test_relabel_probability", "test_relabelled_fraction"],
        why="1/(k+1) is the fraction of real goals, not of relabelled ones",
    ),
    Mutant(
        "transitions_uniform_over_episodes", "her.py",
        old="    flat = rng.integers(0, ends[-1], size=batch_size)\n"
            '    episode = np.searchsorted(ends, flat, side="right")',
        new="    episode = rng.integers(0, len(length), size=batch_size)\n"
            "    flat = ends[episode] - length[episode] + rng.integers(0, length[episode])",
        catches=["test_transition_indices_uniform"],
        why="an episode first, then a step: transitions of short episodes are over-sampled",
    ),
    Mutant(
        "searchsorted_left", "her.py", old='side="right"', new='side="left"',
        catches=["test_transition_indices_uniform"],
        why="off-by-one mapping of flat indices to episodes (t = length[episode] at episode ends)",
    ),
    Mutant(
        "next_observation_is_current", "her.py",
        old='"next_observation": storage.observation[episode, t + 1],',
        new='"next_observation": storage.observation[episode, t],',
        catches=["test_batch_fields_match_transitions"],
        why="s_t stored as s_{t+1}: the target bootstraps from the wrong state",
    ),
    Mutant(
        "random_goal_off_by_one", "her.py",
        old="new_goal = storage.achieved_goal[other, t_other + 1]",
        new="new_goal = storage.achieved_goal[other, t_other]",
        catches=["test_random_goals"],
        why="random goals from ag_t of the drawn transition instead of the goal it reached",
    ),
    Mutant(
        "target_bootstraps_terminal", "dqn.py",
        old="y = reward + gamma * (1.0 - terminated) * next_q.max(dim=-1).values",
        new="y = reward + gamma * next_q.max(dim=-1).values",
        catches=["test_goal_conditioned_target"],
        why="bootstrapping through the success that ended the episode",
    ),
    Mutant(
        "target_mean_over_actions", "dqn.py",
        old="next_q.max(dim=-1).values", new="next_q.mean(dim=-1)",
        catches=["test_goal_conditioned_target"],
        why="expected SARSA under a uniform policy instead of the greedy max",
    ),
]
