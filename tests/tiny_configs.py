"""Network sizes small enough for fast CPU tests of the learning code, and an SLR policy of any size."""

from slr_warp.algorithms.config import AlgorithmConfig, NetworkConfig

SMALL = NetworkConfig(
    actor_hidden_dims=(16,),
    critic_hidden_dims=(16,),
    encoder_hidden_dims=(16,),
    transition_hidden_dims=(16,),
    latent_dim=4,
)


def slr_policy(obs_dim: int, action_dim: int, history_length: int, network: NetworkConfig = SMALL):
    """The SLR policy (a LatentActorCritic over SLR's block) as the method factory builds it."""
    from slr_warp.algorithms.methods.spec import build_method
    from slr_warp.algorithms.shapes import EnvShapes

    shapes = EnvShapes(obs_dim, action_dim, history_length, 10, 0)
    return build_method(AlgorithmConfig(method="slr", network=network), shapes).policy
