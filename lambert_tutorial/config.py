"""Configuration dataclasses, one per component, with a one-line reason beside every value."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class BertConfig:
    """The BERT part (paper Table 1 gives d, heads and layers)."""

    d_model: int = 64  # paper Table 1: embedding token size
    n_heads: int = 4  # paper Table 1
    n_layers: int = 3  # paper Table 1
    d_ff: int = 256  # 4 * d_model, the BERT convention (not given in the paper)
    dropout: float = 0.0  # none: dropout noise would leak into the PPO ratio pi_theta / pi_old


@dataclass
class CnnGruConfig:
    """The CNN+GRU baseline, sized like rl-starter-files' ACModel with --text."""

    word_dim: int = 32  # rl-starter-files: word embedding size
    text_dim: int = 128  # rl-starter-files: GRU hidden size
    conv_channels: tuple[int, int, int] = (16, 32, 64)  # rl-starter-files' three 2x2 convolutions


@dataclass
class HeadsConfig:
    """Actor and critic MLPs shared by every model (rl-starter-files' sizes)."""

    hidden: int = 64  # one tanh hidden layer, as rl-starter-files' actor and critic


@dataclass
class MaskConfig:
    """Mask prediction (paper sec. 3.2.1)."""

    copies: int = 1  # D, masked copies per sample; the paper leaves D open, 1 keeps the update cost of plain PPO
    rate: float | None = None  # None: P = 1/(2N), 1/(2M) (the paper's formula); 0.05: the "5%" of its prose


@dataclass
class ModelConfig:
    """Which agent, and the sizes of its parts."""

    name: str = "lambert"  # lambert | lambert-noml | cnn-gru (the paper's three comparison models)
    bert: BertConfig = field(default_factory=BertConfig)  # lambert and lambert-noml
    cnn_gru: CnnGruConfig = field(default_factory=CnnGruConfig)  # cnn-gru
    heads: HeadsConfig = field(default_factory=HeadsConfig)  # all three: the same actor-critic heads
