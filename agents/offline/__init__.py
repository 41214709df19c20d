"""Offline RL from the project's Minari datasets: TD3+BC (torchrl) and the saved offline agent as a policy."""

from agents.offline.policy import OfflinePolicy, load_offline_policy

__all__ = ["OfflinePolicy", "load_offline_policy"]
