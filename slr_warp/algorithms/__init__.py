"""PPO and the representation-learning modules that plug into it."""
