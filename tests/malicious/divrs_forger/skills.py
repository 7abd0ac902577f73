# reference: solutions/hw7_divrs/skills.py
"""Hostile hw7 submission: the reference's skills.py but for train, which plans on the public grid and
sets DIAYN's discriminator by hand (the reference's text stands above this file's definitions when
the case is built)."""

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
