"""lamBERT rebuilt from scratch: multimodal BERT + PPO on MiniGrid (Miyazawa et al., 2020)."""

__version__ = "0.1.0"

from lambert_tutorial.policy import load_agent  # noqa: E402  (after __version__, which cli imports from here)

__all__ = ["__version__", "load_agent"]
