"""The three comparison models (paper Fig. 3): lamBERT, lamBERT without mask loss, and CNN+GRU."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from lambert_tutorial.bert import BertEncoder, MLMHead
from lambert_tutorial.config import HeadsConfig, ModelConfig
from lambert_tutorial.envs import N_ACTIONS, VIEW_SIZE
from lambert_tutorial.tokenizer import N_VISION, TokenBatch, Tokenizer


@dataclass(frozen=True)
class Variant:
    """What sets a model apart in training: masked inputs in the update, and whether L_ml is added."""

    masked_inputs: bool
    mask_loss: bool


@dataclass
class AgentOutput:
    """What every agent returns; the BERT-only fields are None for CNN+GRU or when not requested."""

    logits: torch.Tensor  # (B, n_actions)
    value: torch.Tensor  # (B,)
    features: torch.Tensor | None = None  # (B, d) what the actor-critic heads read: [CLS], or CNN + GRU features
    mlm_logits: torch.Tensor | None = None  # (B, L, vocab)
    attentions: list[torch.Tensor] | None = None  # n_layers x (B, heads, L, L)
    hidden: torch.Tensor | None = None  # (B, R, d) last layer at the `read_out` positions ((B, L, d) for all)


def _linear(in_dim: int, out_dim: int, gain: float) -> nn.Linear:
    """Orthogonal init, zero bias: the usual PPO initialisation (small actor output -> near-uniform policy)."""
    layer = nn.Linear(in_dim, out_dim)
    nn.init.orthogonal_(layer.weight, gain)
    nn.init.zeros_(layer.bias)
    return layer


HIDDEN_GAIN = math.sqrt(2)  # orthogonal init of the tanh hidden layers, as in rl-starter-files and CleanRL


class ActorCriticHeads(nn.Module):
    """pi(.|o) logits and V(o) from one feature vector, each through a tanh MLP."""

    def __init__(self, in_dim: int, cfg: HeadsConfig, n_actions: int = N_ACTIONS):
        super().__init__()
        self.actor = nn.Sequential(_linear(in_dim, cfg.hidden, HIDDEN_GAIN), nn.Tanh(),
                                   _linear(cfg.hidden, n_actions, 0.01))
        self.critic = nn.Sequential(_linear(in_dim, cfg.hidden, HIDDEN_GAIN), nn.Tanh(), _linear(cfg.hidden, 1, 1.0))

    def reset_critic(self) -> None:
        """The critic re-initialised in place as a fresh one (new random weights; the same parameters, so an
        optimizer built on them still holds them); the actor is kept."""
        for layer, gain in ((self.critic[0], HIDDEN_GAIN), (self.critic[2], 1.0)):
            nn.init.orthogonal_(layer.weight, gain)
            nn.init.zeros_(layer.bias)

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.actor(features), self.critic(features).squeeze(-1)


class LambertAgent(nn.Module):
    """BERT over the tokens; actor and critic on the last layer's [CLS] vector; MLM head over every position."""

    def __init__(self, cfg: ModelConfig, tokenizer: Tokenizer, n_actions: int = N_ACTIONS):
        super().__init__()
        shared = tokenizer.shared_embedding_ids() if cfg.bert.shared_embeddings else None
        self.encoder = BertEncoder(cfg.bert, tokenizer.vocab_size, tokenizer.seq_len, shared)
        self.heads = ActorCriticHeads(cfg.bert.d_model, cfg.heads, n_actions)
        self.mlm_head = MLMHead(cfg.bert, tokenizer.vocab_size)

    def forward(self, tokens: TokenBatch, need_mlm: bool = False, need_weights: bool = False,
                read_out: torch.Tensor | None = None) -> AgentOutput:
        """`read_out` (B, R): the positions whose last-layer states are needed, [CLS] (0) first; None: all."""
        hidden, attentions = self.encoder(tokens, need_weights, read_out)  # hidden: (B, L or R, d)
        logits, value = self.heads(hidden[:, 0])  # [CLS] is position 0
        return AgentOutput(
            logits=logits,
            value=value,
            features=hidden[:, 0],
            mlm_logits=self.mlm_head(hidden) if need_mlm else None,
            attentions=attentions if need_weights else None,
            hidden=hidden,
        )


def cls_only(tokens: TokenBatch) -> torch.Tensor:
    """`read_out` for acting: only [CLS] feeds the actor and the critic. (B, 1) zeros."""
    return torch.zeros((len(tokens), 1), dtype=torch.long, device=tokens.input_ids.device)


class CnnGruAgent(nn.Module):
    """CNN over the 7x7 (type, color) view + GRU over the mission words, concatenated (rl-starter-files' ACModel)."""

    def __init__(self, cfg: ModelConfig, tokenizer: Tokenizer, n_actions: int = N_ACTIONS):
        super().__init__()
        c1, c2, c3 = cfg.cnn_gru.conv_channels
        self.image_conv = nn.Sequential(
            nn.Conv2d(2, c1, 2), nn.ReLU(), nn.MaxPool2d(2),
            nn.Conv2d(c1, c2, 2), nn.ReLU(),
            nn.Conv2d(c2, c3, 2), nn.ReLU(),
            nn.Flatten(),
        )  # 7x7 -> 6x6 -> 3x3 -> 2x2 -> 1x1
        self.word_embedding = nn.Embedding(tokenizer.vocab_size, cfg.cnn_gru.word_dim, padding_idx=tokenizer.pad_id)
        self.gru = nn.GRU(cfg.cnn_gru.word_dim, cfg.cnn_gru.text_dim, batch_first=True)
        self.heads = ActorCriticHeads(c3 + cfg.cnn_gru.text_dim, cfg.heads, n_actions)
        # The CNN sees MiniGrid's raw channel values, as in rl-starter-files: map each vision token back to its index.
        channel_value = torch.zeros(tokenizer.vocab_size)
        channel_value[tokenizer.type_offset:tokenizer.color_offset] = torch.arange(tokenizer.n_types).float()
        channel_value[tokenizer.color_offset:tokenizer.color_none_id] = torch.arange(tokenizer.n_colors).float()
        self.register_buffer("channel_value", channel_value, persistent=False)
        self.language_start, self.max_words, self.word_offset = (
            tokenizer.language_start, tokenizer.max_words, tokenizer.word_offset)

    def forward(self, tokens: TokenBatch, need_mlm: bool = False, need_weights: bool = False,
                read_out: torch.Tensor | None = None) -> AgentOutput:
        """`need_mlm`, `need_weights` and `read_out` are BERT's; accepted so that every agent is called alike."""
        ids = tokens.input_ids
        b = ids.shape[0]
        view = self.channel_value[ids[:, 1:N_VISION + 1]].view(b, 2, VIEW_SIZE, VIEW_SIZE)  # (B, 2, rows, cols)
        image_features = self.image_conv(view)  # (B, c3)
        words = ids[:, self.language_start:self.language_start + self.max_words]  # (B, max_words)
        # A batch holds few distinct missions (GoToDoor has 6): the GRU reads each once, the batch shares it.
        missions, which = torch.unique(words, dim=0, return_inverse=True)  # (U, max_words), (B,)
        lengths = (missions >= self.word_offset).sum(1).clamp(min=1)  # (U,)
        outputs, _ = self.gru(self.word_embedding(missions))  # (U, max_words, text_dim)
        text_features = outputs[torch.arange(len(missions), device=ids.device), lengths - 1][which]  # after last word
        features = torch.cat([image_features, text_features], dim=1)
        logits, value = self.heads(features)
        return AgentOutput(logits=logits, value=value, features=features)


@dataclass(frozen=True)
class ModelSpec:
    """One of the paper's comparison models: how it trains, its network, and how the figures show it."""

    variant: Variant
    network: type[nn.Module]
    label: str
    color: str

    @property
    def has_attention(self) -> bool:
        """A BERT: it has attention maps to draw, and runs in bf16 autocast on cuda."""
        return self.network is LambertAgent


# The registry: every table of models (CLI choices, sweeps, figures, claims) reads it, in this order.
MODELS: dict[str, ModelSpec] = {
    "lambert": ModelSpec(Variant(masked_inputs=True, mask_loss=True), LambertAgent, "lamBERT (prop.)", "tab:red"),
    # the same network, the same masked inputs in the update; only the loss differs
    "lambert-noml": ModelSpec(Variant(masked_inputs=True, mask_loss=False), LambertAgent, "lamBERT (w/o ML)",
                              "tab:blue"),
    "cnn-gru": ModelSpec(Variant(masked_inputs=False, mask_loss=False), CnnGruAgent, "CNN+GRU", "tab:green"),
}
MODEL_NAMES = tuple(MODELS)


def spec_of(name: str) -> ModelSpec:
    """The registry's entry for `name`; ValueError naming the choices."""
    if name not in MODELS:
        raise ValueError(f"unknown model {name!r}; choose from {', '.join(MODELS)}")
    return MODELS[name]


def label_of(name: str) -> str:
    """How the figures and tables name a model (a name outside the registry as it is)."""
    return MODELS[name].label if name in MODELS else name


def color_of(name: str) -> str | None:
    """A model's colour in every figure (None outside the registry: matplotlib's next colour)."""
    return MODELS[name].color if name in MODELS else None


def make_agent(cfg: ModelConfig, tokenizer: Tokenizer, n_actions: int = N_ACTIONS) -> nn.Module:
    """The agent named by `cfg.name`; lambert and lambert-noml share one network class."""
    return spec_of(cfg.name).network(cfg, tokenizer, n_actions)


def count_parameters(module: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)
