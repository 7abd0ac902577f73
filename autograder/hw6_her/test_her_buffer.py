"""Part 2: the hindsight replay buffer, checked by its invariants on a coded storage.

The probe stores episodes whose entries name their own place (``s_t`` of episode ``e`` is
``(e, t, 7)``, ``ag_t`` is ``(e, t)``, the action is ``1000 e + t``, the original goal ``(-1, -1)``),
so every sampled field can be decoded here and checked against what it must be. Expected values
are counted and decoded in this file, never taken from the submission.
"""

import numpy as np

from autograder.api import graded

LENGTHS = [5, 1, 8, 3, 12]  # unequal on purpose: sampling must be uniform over transitions, not episodes
ORIGINAL_GOAL = np.array([-1.0, -1.0])


def _batch(sub, grade, strategy, k=4, n=20_000, seed=0, lengths=LENGTHS):
    out = sub.probe("her_batch", lengths=lengths, strategy=strategy, k=k, batch_size=n, seed=seed)
    for key, shape in (("observation", (n, 3)), ("next_observation", (n, 3)), ("achieved_goal", (n, 2)),
                       ("next_achieved_goal", (n, 2)), ("desired_goal", (n, 2)), ("action", (n,)),
                       ("reward", (n,)), ("terminated", (n,)), ("relabelled", (n,))):
        if key not in out:
            grade.fail(f"sample_her_batch returned no {key!r}; it must return the eight transition fields "
                       "and the 'relabelled' mask")
        grade.array(out[key], shape=shape, name=f"batch[{key!r}]")
    return out


def _decode(out):
    """(episode, t) of each sampled transition, and (episode', t') of its goal (-1, -1 when original)."""
    e = np.rint(out["observation"][:, 0]).astype(int)
    t = np.rint(out["observation"][:, 1]).astype(int)
    ge = np.rint(out["desired_goal"][:, 0]).astype(int)
    gt = np.rint(out["desired_goal"][:, 1]).astype(int)
    return e, t, ge, gt


def _relabelled(out):
    return ~np.all(out["desired_goal"] == ORIGINAL_GOAL, axis=1)


@graded(points=1, visibility="visible")
def test_relabel_probability(sub, grade):
    """relabel_probability: k/(k+1) of the sampled transitions carry a hindsight goal"""
    got = [sub.call("her.relabel_probability", k) for k in (0, 1, 4, 9)]
    want = [0.0, 0.5, 0.8, 0.9]
    grade.check(np.allclose(np.asarray(got, dtype=float), want),
                f"relabel_probability(k) for k = 0, 1, 4, 9 gave {got}, expected {want}: with one real and k "
                "relabelled copies of each transition, a uniform draw is relabelled with probability k/(k+1)")


@graded(points=3, visibility="visible")
def test_transition_indices_uniform(sub, grade):
    """sample_transition_indices: valid (episode, t), uniform over transitions of unequal episodes"""
    n = 116_000
    ep, t = sub.probe("transition_indices", lengths=LENGTHS, batch_size=n, seed=1)
    ep, t = grade.array(ep, shape=(n,), name="episode"), grade.array(t, shape=(n,), name="t")
    grade.check(bool(np.all(ep == np.rint(ep)) and np.all(t == np.rint(t))),
                "episode and t must be integer indices")
    ep, t = np.rint(ep).astype(int), np.rint(t).astype(int)
    lengths = np.asarray(LENGTHS)
    valid = (ep >= 0) & (ep < len(lengths)) & (t >= 0) & (t < lengths[np.clip(ep, 0, len(lengths) - 1)])
    if not grade.part(1, bool(valid.all()),
                      f"{int((~valid).sum())} draws are outside their episode: need 0 <= t < length[episode] "
                      "(an off-by-one in mapping a flat index to (episode, t)? searchsorted side='right')"):
        grade.part(2, False, "uniformity not checked: the draws must first lie inside their episodes")
        return
    counts = np.zeros((len(lengths), lengths.max()))
    np.add.at(counts, (ep, t), 1)
    expected = n / lengths.sum()  # 4000 per transition; binomial sd about 63, i.e. 1.6%
    flat = np.concatenate([counts[e, :L] for e, L in enumerate(lengths)])
    ok = np.all(np.abs(flat - expected) < 0.08 * expected)
    grade.part(2, bool(ok),
               "some transitions are drawn far more often than others: draw uniformly over all "
               f"{lengths.sum()} stored transitions (an episode of 12 steps is drawn 12 times as often as "
               "one of 1 step), not an episode first and then a step; the last step of an episode must be "
               f"drawn too. Counts per episode: {[int(counts[e].sum()) for e in range(len(lengths))]}, "
               f"expected {[int(expected * L) for L in lengths]}")


@graded(points=2, visibility="visible")
def test_hindsight_goal_index(sub, grade):
    """hindsight_goal_index: final = T, future in {t+1..T}, episode in {1..T}, both ends reached"""
    rng = np.random.default_rng(11)
    length = rng.integers(1, 9, size=20_000)
    t = np.floor(rng.random(20_000) * length).astype(np.int64)
    final = grade.array(sub.probe("goal_index", t=t, lengths=length, strategy="final", seed=0), shape=t.shape,
                        name="hindsight_goal_index(..., 'final')")
    future = grade.array(sub.probe("goal_index", t=t, lengths=length, strategy="future", seed=1),
                         shape=t.shape, name="hindsight_goal_index(..., 'future')")
    episode = grade.array(sub.probe("goal_index", t=t, lengths=length, strategy="episode", seed=2),
                          shape=t.shape, name="hindsight_goal_index(..., 'episode')")
    ok_final = np.array_equal(final, length)
    ok_future = (np.all((future >= t + 1) & (future <= length)) and np.any(future == t + 1)
                 and np.any((future == length) & (t + 1 < length)))
    ok_episode = np.all((episode >= 1) & (episode <= length)) and np.any(episode == 1) and np.any(episode == length)
    grade.part(0.5, bool(ok_final), "final must be t' = T (ag_T, the achieved goal after the last action), "
               "i.e. the episode length itself")
    grade.part(1, bool(ok_future), "future must be uniform in {t+1, ..., T}: both the next state t+1 and the "
               "last state T must occur, nothing outside")
    grade.part(0.5, bool(ok_episode), "episode must be uniform in {1, ..., T} (both ends included)")


@graded(points=2, visibility="visible")
def test_batch_fields_match_transitions(sub, grade):
    """sample_her_batch: s_t, s_{t+1}, ag_t, ag_{t+1}, action of one transition travel together"""
    out = _batch(sub, grade, "future", k=4, n=5_000)
    e, t, _, _ = _decode(out)
    lengths = np.asarray(LENGTHS)
    grade.check(bool(np.all((e >= 0) & (e < len(lengths)) & (t >= 0) & (t < lengths[np.clip(e, 0, 4)]))),
                "batch['observation'] holds states that are not the start of a stored transition "
                "(t must be below the episode's length: s_T has no action)")
    ok_next = np.array_equal(out["next_observation"][:, :2], np.stack([e, t + 1], 1))
    ok_ag = np.array_equal(out["achieved_goal"], np.stack([e, t], 1))
    ok_next_ag = np.array_equal(out["next_achieved_goal"], np.stack([e, t + 1], 1))
    ok_action = np.array_equal(np.rint(out["action"]).astype(int), 1000 * e + t)
    grade.part(1, ok_next and ok_action,
               "next_observation / action do not belong to the sampled transition: next_observation is "
               "storage.observation[episode, t + 1] and action is storage.action[episode, t]")
    grade.part(1, ok_ag and ok_next_ag,
               "achieved_goal must be ag_t = storage.achieved_goal[episode, t] and next_achieved_goal "
               "ag_{t+1} = storage.achieved_goal[episode, t + 1]")


@graded(points=2, visibility="visible")
def test_relabelled_fraction(sub, grade):
    """sample_her_batch: the relabelled fraction matches k (k = 4, 1, 0)"""
    for k, want in ((4, 0.8), (1, 0.5), (0, 0.0)):
        out = _batch(sub, grade, "future", k=k, n=20_000, seed=2 + k)
        frac = float(_relabelled(out).mean())  # binomial sd at most 0.0036
        flag = np.asarray(out["relabelled"]).astype(bool)
        grade.check(abs(frac - want) < 0.02,
                    f"with k = {k}, {frac:.3f} of the sampled transitions carry a new goal, expected {want}: "
                    "relabel each transition independently with probability k / (k + 1)")
        grade.check(np.array_equal(flag, _relabelled(out)),
                    "batch['relabelled'] does not say which transitions got a new goal")


@graded(points=4, visibility="visible")
def test_future_goals(sub, grade):
    """future strategy: goals achieved later in the same episode, the next state and the last included"""
    out = _batch(sub, grade, "future", k=4, n=40_000, seed=7)
    e, t, ge, gt = _decode(out)
    rel = _relabelled(out)
    lengths = np.asarray(LENGTHS)
    e, t, ge, gt = e[rel], t[rel], ge[rel], gt[rel]
    same = ge == e
    grade.check(bool(same.all()), "future goals must come from the transition's own episode")
    T = lengths[e]
    inside = (gt >= t + 1) & (gt <= T)
    if np.any(gt == t) and not np.any(gt == t + 1):
        grade.fail("future goals include the current achieved goal ag_t and never the next one ag_{t+1}: "
                   "draw from storage.achieved_goal[episode, t'] with t' in {t+1, ..., T} (the achieved goal "
                   "of a transition is the one it leads to, ag_{t+1})")
    grade.part(2, bool(inside.all()),
               f"{int((~inside).sum())} of {len(t)} future goals are not in {{ag_(t+1), ..., ag_T}}: "
               f"found t' - t in {sorted(set((gt - t).tolist()))[:8]} and t' up to T + "
               f"{int((gt - T).max())}; check the bounds of the future index")
    # next state included, last state included, uniform in between: episode 4 (T = 12), transition t = 3
    sel = (e == 4) & (t == 3)
    counts = np.bincount(gt[sel] - t[sel], minlength=10)[1:10] if sel.any() else np.zeros(9)
    freq = counts / max(1, sel.sum())  # about 620 draws over 9 values: sd of each frequency ~0.012
    uniform = np.all(np.abs(freq - 1 / 9) < 0.05)
    grade.part(1, bool(np.any(gt == t + 1) and np.any(gt == T)),
               "the future strategy never picks the next state ag_{t+1} or never the last one ag_T: "
               "t' is uniform in {t+1, ..., T}, both ends included")
    grade.part(1, bool(uniform),
               f"for t = 3 in an episode of 12 steps, t' - t over 1..9 has frequencies {np.round(freq, 3)}; "
               "expected 1/9 each (t' uniform in {t+1, ..., T})")


@graded(points=2, visibility="visible")
def test_final_goal_is_last_achieved(sub, grade):
    """final strategy: the relabelled goal is the last achieved goal ag_T of the episode"""
    out = _batch(sub, grade, "final", k=4, n=5_000, seed=3)
    e, t, ge, gt = _decode(out)
    rel = _relabelled(out)
    T = np.asarray(LENGTHS)[e[rel]]
    ok = np.all(ge[rel] == e[rel]) and np.all(gt[rel] == T)
    off = sorted(set((gt[rel] - T).tolist()))
    grade.check(bool(ok), f"final goals differ from ag_T = storage.achieved_goal[episode, length]: t' - T in {off} "
                "(T + 1 achieved goals are stored; the last one is at index length, not length - 1)")


@graded(points=2, visibility="hidden")
def test_episode_goals(sub, grade):
    """episode strategy: goals are achieved goals ag_1 .. ag_T of the same episode, uniformly"""
    out = _batch(sub, grade, "episode", k=4, n=20_000, seed=4)
    e, t, ge, gt = _decode(out)
    rel = _relabelled(out)
    T = np.asarray(LENGTHS)[e[rel]]
    grade.check(bool(np.all(ge[rel] == e[rel]) and np.all((gt[rel] >= 1) & (gt[rel] <= T))),
                "episode goals must be ag_1 .. ag_T of the transition's own episode (the states its "
                "transitions lead to)")
    sel = e[rel] == 4  # T = 12: about 6000 draws, frequency sd ~0.004
    freq = np.bincount(gt[rel][sel], minlength=13)[1:13] / max(1, sel.sum())
    grade.part(2, bool(np.all(np.abs(freq - 1 / 12) < 0.025)),
               f"in an episode of 12 steps the episode goals have frequencies {np.round(freq, 3)} over "
               "t' = 1..12; expected 1/12 each, independent of t")


@graded(points=2, visibility="hidden")
def test_random_goals(sub, grade):
    """random strategy: achieved goals of any stored transition, uniformly over transitions"""
    out = _batch(sub, grade, "random", k=4, n=30_000, seed=5)
    e, t, ge, gt = _decode(out)
    rel = _relabelled(out)
    lengths = np.asarray(LENGTHS)
    valid = (ge[rel] >= 0) & (ge[rel] < len(lengths))
    grade.check(bool(valid.all()), "random goals must be achieved goals of stored episodes")
    Tg = lengths[ge[rel]]
    grade.part(1, bool(np.all((gt[rel] >= 1) & (gt[rel] <= Tg)) and np.mean(ge[rel] != e[rel]) > 0.5),
               "random goals must be ag_{t'+1} of an independently drawn transition (episode', t') of any "
               "stored episode: found goals outside ag_1 .. ag_T, or almost only from the own episode")
    share = np.bincount(ge[rel], minlength=len(lengths)) / rel.sum()
    grade.part(1, bool(np.all(np.abs(share - lengths / lengths.sum()) < 0.02)),
               f"random goals come from the episodes with shares {np.round(share, 3)}, expected "
               f"{np.round(lengths / lengths.sum(), 3)} (uniform over transitions, like the batch itself)")


@graded(points=4, visibility="visible")
def test_rewards_recomputed(sub, grade):
    """sample_her_batch: rewards and termination recomputed for the relabelled goals, once per batch"""
    out = _batch(sub, grade, "future", k=4, n=20_000, seed=6)
    e, t, _, _ = _decode(out)
    rel = _relabelled(out)
    # the reward is r(ag_{t+1}, g): 0 exactly when the goal is the achieved goal (e, t + 1)
    hit = np.all(out["desired_goal"] == np.stack([e, t + 1], 1), axis=1)
    want_r = np.where(hit, 0.0, -1.0)
    reward = out["reward"]
    if np.all(reward == -1.0):
        grade.fail("every reward is -1 although many relabelled goals are the next achieved goal: the "
                   "rewards were not recomputed for the new goals (stale rewards), or were computed with "
                   "ag_t instead of ag_{t+1}")
    grade.part(2, bool(np.array_equal(reward[rel], want_r[rel])),
               f"{int((reward[rel] != want_r[rel]).sum())} relabelled transitions have the wrong reward: it is "
               "compute_reward(next_achieved_goal, new_goal), ag_{t+1} and the goal after relabelling")
    grade.part(1, bool(np.array_equal(reward[~rel], want_r[~rel])),
               "transitions that keep their goal must keep their reward")
    term = np.asarray(out["terminated"]).astype(float)
    grade.part(0.5, bool(np.array_equal(term, hit.astype(float))),
               "terminated must be recomputed like the reward: compute_terminated(next_achieved_goal, goal) "
               "(reaching a relabelled goal ends that relabelled episode)")
    grade.part(0.5, out["calls_reward"] == 1 and out["calls_terminated"] == 1,
               f"compute_reward was called {out['calls_reward']} times and compute_terminated "
               f"{out['calls_terminated']} times for one batch: call each once, vectorized over the batch")
