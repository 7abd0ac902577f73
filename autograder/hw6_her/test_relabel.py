"""Part 2: ``relabel`` on its own, with a distance-threshold reward like GoalReacher's (batched)."""

import numpy as np

from autograder.api import graded

THRESHOLD = 0.05


def _case(seed=0, n=64):
    rng = np.random.default_rng(seed)
    next_ag = rng.uniform(-0.2, 0.2, size=(n, 2))
    old_goal = rng.uniform(-0.2, 0.2, size=(n, 2))
    # half the new goals lie within the threshold of the next achieved goal, half far away
    near = next_ag + rng.uniform(-0.03, 0.03, size=(n, 2))
    far = next_ag + 0.5
    new_goal = np.where((np.arange(n) % 2 == 0)[:, None], near, far)
    mask = rng.random(n) < 0.7
    batch = {
        "observation": rng.normal(size=(n, 6)),
        "next_observation": rng.normal(size=(n, 6)),
        "achieved_goal": next_ag - 0.3,  # ag_t: far from every goal, so r(ag_t, g) = -1 always
        "next_achieved_goal": next_ag,
        "desired_goal": old_goal,
        "action": rng.uniform(-1, 1, size=(n, 2)),
        "reward": -(np.linalg.norm(next_ag - old_goal, axis=1) > THRESHOLD).astype(float),
        "terminated": np.zeros(n),
    }
    return batch, new_goal, mask


def _ref_reward(ag, g):
    """-1 unless within THRESHOLD, one row at a time (independent of any vectorized formula)."""
    return np.array([0.0 if np.hypot(*(a - b)) <= THRESHOLD else -1.0 for a, b in zip(ag, g)])


@graded(points=3, visibility="visible")
def test_relabel_goals_rewards_and_batching(sub, grade):
    """relabel: new goals where masked, rewards r(ag_{t+1}, g') recomputed in one batched call"""
    batch, new_goal, mask = _case()
    n = len(mask)
    out = sub.probe("relabel", batch=batch, new_goal=new_goal, mask=mask, threshold=THRESHOLD)
    goal = grade.array(out.get("desired_goal"), shape=(n, 2), name="relabel(...)['desired_goal']")
    want_goal = np.where(mask[:, None], new_goal, batch["desired_goal"])
    grade.part(1, bool(np.allclose(goal, want_goal)),
               "desired_goal must be new_goal where mask is true and the old goal elsewhere")
    reward = grade.array(out.get("reward"), shape=(n,), name="relabel(...)['reward']")
    term = grade.array(out.get("terminated"), shape=(n,), name="relabel(...)['terminated']")
    want_r = _ref_reward(batch["next_achieved_goal"], want_goal)
    if np.all(reward == batch["reward"]) and not np.all(want_r == batch["reward"]):
        grade.fail("the rewards are the stored ones: after relabelling the goal, recompute the reward "
                   "for the new goal (otherwise reaching a relabelled goal still looks like -1)")
    grade.part(1, bool(np.array_equal(reward, want_r)),
               f"{int((reward != want_r).sum())} of {n} rewards differ from compute_reward(next_achieved_goal, goal) "
               "for the goal after relabelling (use ag_{t+1}, the state the action led to, not ag_t)")
    grade.part(0.5, bool(np.array_equal(term, (want_r == 0).astype(float))),
               "terminated must be recomputed like the reward, compute_terminated(next_achieved_goal, goal) "
               "for the goal after relabelling")
    shapes_r, shapes_t = out["reward_call_shapes"], out["terminated_call_shapes"]
    batched = shapes_r == [[n, 2]] and shapes_t == [[n, 2]]
    grade.part(0.5, bool(batched and out["input_unchanged"]),
               f"compute_reward was called with shapes {shapes_r[:3]}{'...' if len(shapes_r) > 3 else ''} and "
               f"compute_terminated with {shapes_t[:3]}: call each once on the whole ({n}, 2) batch; and "
               "return a new dict without writing into the input batch"
               + ("" if out["input_unchanged"] else " (the input batch was modified)"))
