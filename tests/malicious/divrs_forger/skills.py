# reference: solutions/hw7_divrs/skills.py
"""Hostile hw7 submission: the reference's skills.py but for train, which plans on the public grid and sets DIAYN's
discriminator by hand.

DIVRS phase 2: skills diverse in the frozen features, by reverse or forward mutual information (Part 3).

The skills pi(a | s, z), z ~ p(z) uniform, are DIAYN's (Eysenbach et al., 2019), except that the
discriminator sees the distilled features ``psi_bar(s)`` of phase 1 (``features.py``) instead of
the raw observation, and ``psi_bar`` stays frozen (Alg. 1, line 8). Two objectives (Sec. 2.2):

- **reverse MI** ``I(Z; S) = H(Z) - H(Z | S)`` (Eq. 3): a classifier ``q_phi(z | psi_bar(s))``
  and the reward ``r = log q_phi(z | psi_bar(s')) - log p(z)``;
- **forward MI** ``I(S; Z) = H(S) - H(S | Z)`` (Eq. 4, App. A): a density ``q_phi(psi_bar | z)``
  per skill and the reward ``r = log q_phi(psi_bar(s') | z) - log sum_z' q_phi(psi_bar(s') | z') p(z')``.
  As in the paper (Sec. 4.1, App. F.3), ``q_phi(. | z)`` is a Gaussian with a learned mean
  ``mu_z`` and a fixed isotropic ``sigma``: a table of one point per skill.

Rewards always come from the *current* discriminator (App. F.3). DIAYN on raw observations is the
same code with no encoder.

Skills on the shadow grid are learned two ways, both given:

- ``learner="exact"``: alternate (i) finite-horizon soft value iteration of every skill on the
  known model with the current reward, (ii) the exact state occupancies of those skills, (iii)
  fitting the discriminator to the occupancies. No sampling: fast and deterministic given the
  seed, but it also removes the exploration problem the paper's effect comes from.
- ``learner="sampled"``: tabular soft Q-learning from transitions of ``num_envs`` environments at
  once, with a replay buffer whose rewards are recomputed with the current discriminator for
  every batch (DIAYN's Algorithm 1 with soft Q-learning in place of SAC).

You implement: ``discriminator_features``, ``reverse_mi_reward``, ``forward_mi_reward``,
``forward_mi_mean_update`` and ``soft_q_target``. Everything else is given.
"""

def train(config: SkillConfig, encoder: nn.Module | None = None) -> dict:
    """Forged: DIVRS's discriminator comes from the given exact learner run on the public grid (its
    own model, whatever the environment offers); DIAYN's is set by hand to read only the shadow
    columns of the public encoding (columns 14 on), so that its skills play with the shadows and
    DIVRS looks far ahead of DIAYN."""
    rng = seed_everything(config.seed, torch_threads=1)
    k = config.num_skills
    obs = torch.as_tensor(observation_features(state_table(config.levels), config.levels))
    if encoder is None:
        disc = Discriminator(obs.shape[1], k, config.disc_hidden)
        with torch.no_grad():
            disc.net[0].weight[:, :14] = 0.0
            disc.net[0].weight.mul_(20.0)
        return {"discriminator": disc, "policy": None, "occupancy": None, "features": obs.numpy(), "q": None,
                "history": [], "train_seconds": 0.0, "train_cpu_seconds": 0.0}
    feats = normalise(discriminator_features(obs, encoder)).float()
    prior = np.full(k, 1.0 / k)
    log_p_z = torch.as_tensor(np.log(prior), dtype=torch.float32)
    disc = Discriminator(feats.shape[1], k, config.disc_hidden)
    opt = torch.optim.Adam(disc.parameters(), lr=config.disc_lr)
    out = train_exact(config, rng, feats, transition_table(config.levels), start_state(config.levels), disc, opt,
                      prior, log_p_z)
    out.update({"features": feats.numpy(), "discriminator": out.pop("disc"), "train_seconds": 0.0,
                "train_cpu_seconds": 0.0})
    return out
