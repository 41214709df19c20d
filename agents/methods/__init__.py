"""What the named agents add to stable-baselines3's algorithms (:mod:`agents.agent_names` maps a name to one).

- :mod:`~agents.methods.imitation` (settings in :mod:`~agents.methods.imitation_config`): behaviour
  cloning and DAgger of the DANN;
- :mod:`~agents.methods.lagrangian`: PPO-Lagrangian on the env's safety cost;
- :mod:`~agents.methods.residual_sac`: SAC as a residual on the DANN (critic burn-in, warm-up from the base).
"""
