"""Mask prediction inputs (paper sec. 3.2.1): pick candidates per modality, then 80% [MASK] / 10% random / 10% kept."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from lambert_tutorial.tokenizer import TokenBatch, Tokenizer

IGNORE_INDEX = -100  # label of a position that is not a candidate (PyTorch's cross-entropy default)
MASK_FRACTION, RANDOM_FRACTION = 0.8, 0.1  # the remaining 10% of candidates keep their token


def candidate_probs(tokens: TokenBatch, tokenizer: Tokenizer, rate: float | None = None) -> torch.Tensor:
    """P(candidate) per position, (B, L): 1/(2N) per vision token, 1/(2M) per word; `rate` instead sets one rate."""
    regular = tokens.input_ids >= tokenizer.first_regular_id  # never [PAD], [CLS], [SEP], [MASK]
    vision = regular & (tokens.segment_ids == 0)
    words = regular & (tokens.segment_ids == 1)
    if rate is not None:
        return regular.float() * rate
    n = vision.sum(1, keepdim=True).clamp(min=1)  # (B, 1)
    m = words.sum(1, keepdim=True).clamp(min=1)  # (B, 1)
    return vision / (2.0 * n) + words / (2.0 * m)


def mask_tokens(
    tokens: TokenBatch,
    tokenizer: Tokenizer,
    generator: torch.Generator,
    copies: int = 1,
    rate: float | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """D = `copies` masked versions of each sequence: (masked_ids, labels), both (B * D, L), sample-major.

    Row `i * copies + d` is copy d of sample i. labels hold the original id at candidates, -100 elsewhere.
    A random replacement is drawn uniformly from the regular vocabulary (it may equal the original, as in BERT).
    `rate=None` uses the paper's formula (~1 candidate per sequence); `rate=0.05` is the "5%" of its prose.
    """
    if copies < 1:
        raise ValueError(f"copies must be >= 1, got {copies}")
    if rate is not None and not 0.0 < rate <= 1.0:
        raise ValueError(f"rate must be in (0, 1], got {rate}")
    ids = tokens.input_ids.repeat_interleave(copies, dim=0)  # (B*D, L)
    probs = candidate_probs(tokens, tokenizer, rate).repeat_interleave(copies, dim=0)
    device = ids.device
    candidate = torch.rand(ids.shape, generator=generator, device=device) < probs
    action = torch.rand(ids.shape, generator=generator, device=device)
    random_ids = torch.randint(tokenizer.first_regular_id, tokenizer.vocab_size, ids.shape,
                               generator=generator, device=device)
    masked = torch.where(candidate & (action < MASK_FRACTION), tokenizer.mask_id, ids)
    is_random = candidate & (action >= MASK_FRACTION) & (action < MASK_FRACTION + RANDOM_FRACTION)
    masked = torch.where(is_random, random_ids, masked)
    labels = torch.where(candidate, ids, IGNORE_INDEX)
    return masked, labels


def candidate_positions(labels: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Where each row's candidates are: positions (B, C) and valid (B, C), C = most candidates in one row.

    Rows with fewer candidates are padded with other positions, marked not valid.
    """
    is_candidate = labels != IGNORE_INDEX
    n_max = int(is_candidate.sum(1).max()) if len(labels) else 0
    order = torch.sort(is_candidate.byte(), dim=1, descending=True, stable=True)  # candidates first, in order
    return order.indices[:, :n_max], order.values[:, :n_max].bool()


def mask_loss(mlm_logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """L_ml (eq. 1): mean cross-entropy over candidates only; 0 when the batch has none.

    mlm_logits (..., vocab) and labels (...): every position (B, L) or only the candidates (C,).
    """
    losses = F.cross_entropy(mlm_logits.reshape(-1, mlm_logits.shape[-1]), labels.reshape(-1),
                             ignore_index=IGNORE_INDEX, reduction="sum")
    n_candidates = (labels != IGNORE_INDEX).sum()
    return losses / n_candidates.clamp(min=1)


MASK_PARTS = ("vision", "words", "color_word")  # what the head predicts: view tokens, mission words, the color word


def mask_loss_parts(mlm_logits: torch.Tensor, labels: torch.Tensor, segment_ids: torch.Tensor,
                    color_word_ids: torch.Tensor) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
    """L_ml's summed cross-entropy and candidate count per kind of candidate, outside the graph (for the log).

    mlm_logits (C, vocab), labels (C,) and segment_ids (C,) of the candidates only. Sums and counts, not means, so
    that an update can pool them over minibatches that hold few candidates of a kind (a color word in ~1 of 10).
    """
    with torch.no_grad():
        losses = F.cross_entropy(mlm_logits.float(), labels, reduction="none")
    kinds = {"vision": segment_ids == 0, "words": segment_ids == 1, "color_word": torch.isin(labels, color_word_ids)}
    return {part: (losses[kinds[part]].sum(), kinds[part].float().sum()) for part in MASK_PARTS}
