"""dvi: real-time interception with obstacle avoidance on a learned latent manifold."""

__version__ = "0.1.0"
