"""Network sizes small enough for fast CPU tests of the learning code."""

from slr_warp.algorithms.config import NetworkConfig

SMALL = NetworkConfig(
    actor_hidden_dims=(16,),
    critic_hidden_dims=(16,),
    encoder_hidden_dims=(16,),
    transition_hidden_dims=(16,),
    latent_dim=4,
)
