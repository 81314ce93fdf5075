"""lamBERT rebuilt from scratch: multimodal BERT + PPO on MiniGrid (Miyazawa et al., 2020)."""

__version__ = "0.1.0"
