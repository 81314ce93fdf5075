"""BERT from its parts: embeddings, multi-head self-attention (weights on request), encoder, MLM head."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from lambert_tutorial.config import BertConfig
from lambert_tutorial.tokenizer import TokenBatch


class Embeddings(nn.Module):
    """Token + position + segment embeddings, summed, then LayerNorm (paper sec. 3.2.1).

    `embedding_ids` (vocab,): the row of the token table each id reads (Tokenizer.shared_embedding_ids), so that
    a word and the vision token of the same color or object can share one vector; None: every id its own row.
    """

    def __init__(self, cfg: BertConfig, vocab_size: int, max_len: int, embedding_ids: torch.Tensor | None = None):
        super().__init__()
        ids = torch.arange(vocab_size) if embedding_ids is None else embedding_ids
        self.register_buffer("embedding_ids", ids, persistent=False)
        self.token = nn.Embedding(vocab_size, cfg.d_model)
        self.position = nn.Embedding(max_len, cfg.d_model)
        self.segment = nn.Embedding(2, cfg.d_model)
        self.norm = nn.LayerNorm(cfg.d_model)
        self.dropout = nn.Dropout(cfg.dropout)

    def forward(self, tokens: TokenBatch) -> torch.Tensor:
        x = self.token(self.embedding_ids[tokens.input_ids]) + self.position(tokens.position_ids) + self.segment(tokens.segment_ids)
        return self.dropout(self.norm(x))  # (B, L, d)


class MultiHeadSelfAttention(nn.Module):
    """softmax(QK^T / sqrt(d_head)) V per head, [PAD] keys masked out; one fused projection for Q, K, V."""

    def __init__(self, cfg: BertConfig):
        super().__init__()
        if cfg.d_model % cfg.n_heads:
            raise ValueError(f"d_model={cfg.d_model} is not divisible by n_heads={cfg.n_heads}")
        self.n_heads = cfg.n_heads
        self.qkv = nn.Linear(cfg.d_model, 3 * cfg.d_model)
        self.out = nn.Linear(cfg.d_model, cfg.d_model)
        self.dropout = cfg.dropout

    def forward(self, x: torch.Tensor, pad_mask: torch.Tensor, need_weights: bool = False,
                queries: torch.Tensor | None = None):
        """x (B, L, d), pad_mask (B, L) True at [PAD] -> (output (B, Lq, d), weights (B, heads, Lq, L) or None).

        `queries` (B, Lq, d), default x: the rows to compute. Keys and values always come from every row of x.
        """
        b, length, d = x.shape
        w, bias = self.qkv.weight, self.qkv.bias
        # n projections -> n tensors (B, heads, rows, d_head)
        split = lambda t, n: t.view(b, -1, n, self.n_heads, d // self.n_heads).permute(2, 0, 3, 1, 4)
        if queries is None:
            q, k, v = split(self.qkv(x), 3)
        else:  # the fused weight's first third projects the queries, the rest keys and values
            (q,) = split(F.linear(queries, w[:d], bias[:d]), 1)
            k, v = split(F.linear(x, w[d:], bias[d:]), 2)
        keep = ~pad_mask[:, None, None, :]  # (B, 1, 1, L): which keys may be attended
        dropout = self.dropout if self.training else 0.0
        if need_weights:
            scores = q @ k.transpose(-2, -1) / math.sqrt(q.shape[-1])  # (B, heads, Lq, L)
            weights = scores.masked_fill(~keep, float("-inf")).softmax(dim=-1)
            context = F.dropout(weights, dropout, self.training) @ v
        else:  # fused kernel; same result, no (L, L) weights kept
            weights = None
            context = F.scaled_dot_product_attention(q, k, v, attn_mask=keep, dropout_p=dropout)
        context = context.transpose(1, 2).reshape(b, -1, d)  # (B, Lq, d)
        return self.out(context), weights


class EncoderLayer(nn.Module):
    """Post-LayerNorm block as in BERT: x = LN(x + Attn(x)); x = LN(x + FFN(x)).

    With `cfg.pre_ln`: x = x + Attn(LN(x)); x = x + FFN(LN(x)) (the encoder then adds a final LayerNorm).
    """

    def __init__(self, cfg: BertConfig):
        super().__init__()
        self.attention = MultiHeadSelfAttention(cfg)
        self.norm1 = nn.LayerNorm(cfg.d_model)
        self.ffn = nn.Sequential(nn.Linear(cfg.d_model, cfg.d_ff), nn.GELU(), nn.Linear(cfg.d_ff, cfg.d_model))
        self.norm2 = nn.LayerNorm(cfg.d_model)
        self.dropout = nn.Dropout(cfg.dropout)
        self.pre_ln = cfg.pre_ln

    def forward(self, x: torch.Tensor, pad_mask: torch.Tensor, need_weights: bool = False,
                rows: torch.Tensor | None = None):
        """x (B, L, d) -> (B, L, d); with `rows` (B, R) positions, only those rows are computed: (B, R, d)."""
        pick = (lambda t: t) if rows is None else (lambda t: t.gather(1, rows[..., None].expand(-1, -1, t.shape[-1])))
        if self.pre_ln:
            h = self.norm1(x)
            attended, weights = self.attention(h, pad_mask, need_weights, None if rows is None else pick(h))
            x = pick(x) + self.dropout(attended)
            return x + self.dropout(self.ffn(self.norm2(x))), weights
        attended, weights = self.attention(x, pad_mask, need_weights, None if rows is None else pick(x))
        x = self.norm1(pick(x) + self.dropout(attended))
        return self.norm2(x + self.dropout(self.ffn(x))), weights


class BertEncoder(nn.Module):
    """Embeddings and `n_layers` blocks; returns the last hidden states and, on request, every layer's weights."""

    def __init__(self, cfg: BertConfig, vocab_size: int, max_len: int, embedding_ids: torch.Tensor | None = None):
        super().__init__()
        self.embeddings = Embeddings(cfg, vocab_size, max_len, embedding_ids)
        self.layers = nn.ModuleList(EncoderLayer(cfg) for _ in range(cfg.n_layers))
        self.final_norm = nn.LayerNorm(cfg.d_model) if cfg.pre_ln else nn.Identity()  # pre-LN's residual stream

    def forward(self, tokens: TokenBatch, need_weights: bool = False, read_out: torch.Tensor | None = None):
        """-> (hidden (B, L, d), list of n_layers weights (B, heads, L, L), empty unless need_weights).

        `read_out` (B, R) positions: the last layer computes only those rows, and hidden is (B, R, d). Its other
        rows feed nothing (no layer follows), so skipping them saves a third of the work and changes no result.
        """
        x = self.embeddings(tokens)
        attentions = []
        for i, layer in enumerate(self.layers):
            last = i == len(self.layers) - 1
            x, weights = layer(x, tokens.pad_mask, need_weights, read_out if last else None)
            if need_weights:
                attentions.append(weights)
        return self.final_norm(x), attentions


class MLMHead(nn.Module):
    """BERT's prediction head: dense + GELU + LayerNorm, then logits over the whole vocabulary."""

    def __init__(self, cfg: BertConfig, vocab_size: int):
        super().__init__()
        self.transform = nn.Sequential(nn.Linear(cfg.d_model, cfg.d_model), nn.GELU(), nn.LayerNorm(cfg.d_model))
        self.decoder = nn.Linear(cfg.d_model, vocab_size)

    def forward(self, hidden: torch.Tensor) -> torch.Tensor:
        return self.decoder(self.transform(hidden))  # (B, L, vocab)
