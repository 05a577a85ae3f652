"""Deployment with ``lerobot-rollout``: strategies that keep the DAISS feature contract.

See `config_daiss_rollout` for why DAISS registers its own strategy types.
"""
