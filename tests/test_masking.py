import math

import pytest
import torch
import torch.nn.functional as F

from lambert_tutorial.masking import (IGNORE_INDEX, candidate_positions, candidate_probs, mask_loss, mask_loss_parts,
                                     mask_tokens)
from lambert_tutorial.tokenizer import N_VISION

Z = 4.0  # tolerance in binomial standard deviations: a correct implementation fails ~1 in 16,000 checks


def assert_binomial(count: float, mean: float, variance: float, what: str):
    sd = math.sqrt(variance)
    assert abs(count - mean) <= Z * sd, f"{what}: {count} vs expected {mean:.1f} ± {Z}·{sd:.1f}"


@pytest.fixture(scope="module")
def tokens(tokenizer, real_observations):
    images, missions = real_observations
    return tokenizer.encode(images, missions)


def test_candidate_rates_per_modality_match_1_over_2N_and_1_over_2M(tokenizer, tokens):
    assert len(tokens) >= 10_000
    copies = 4  # 48,000 masked sequences: enough to see a rate that is 3% off
    _, labels = mask_tokens(tokens, tokenizer, torch.Generator().manual_seed(0), copies=copies)
    candidate = labels != IGNORE_INDEX
    ids, segments = (t.repeat_interleave(copies, dim=0) for t in (tokens.input_ids, tokens.segment_ids))
    regular = ids >= tokenizer.first_regular_id
    vision = regular & (segments == 0)
    words = regular & (segments == 1)
    assert not (candidate & ~regular).any()  # [CLS], [SEP], [PAD] never
    n = len(ids)
    p_v = 1 / (2 * N_VISION)
    assert (vision.sum(1) == N_VISION).all()
    assert_binomial(candidate[vision].sum().item(), n * N_VISION * p_v, n * N_VISION * p_v * (1 - p_v), "vision")
    m = words.sum(1).double()  # M per sequence
    p_w = 1 / (2 * m)
    assert_binomial(candidate[words].sum().item(), n / 2, (m * p_w * (1 - p_w)).sum().item(), "words")
    # about one candidate per sequence in all, half of them vision, half language
    assert 0.95 < candidate.sum().item() / n < 1.05


def test_80_10_10_split_of_candidates(tokenizer, tokens):
    masked, labels = mask_tokens(tokens, tokenizer, torch.Generator().manual_seed(1), copies=4)
    candidate = labels != IGNORE_INDEX
    c = candidate.sum().item()
    assert c > 40_000
    r = tokenizer.vocab_size - tokenizer.first_regular_id  # random replacements come from the regular vocabulary
    to_mask = (masked[candidate] == tokenizer.mask_id).sum().item()
    kept = (masked[candidate] == labels[candidate]).sum().item()
    changed = c - to_mask - kept
    for count, p, what in ((to_mask, 0.8, "[MASK]"), (changed, 0.1 * (r - 1) / r, "random"),
                           (kept, 0.1 + 0.1 / r, "kept")):  # a random draw equal to the original counts as kept
        assert_binomial(count, c * p, c * p * (1 - p), what)
    random_ids = masked[candidate & (masked != tokenizer.mask_id) & (masked != labels)]
    assert (random_ids >= tokenizer.first_regular_id).all()  # never a special token


def test_non_candidates_are_untouched_and_labels_hold_the_original(tokenizer, tokens):
    sub = tokens[:500]
    masked, labels = mask_tokens(sub, tokenizer, torch.Generator().manual_seed(2), copies=3)
    original = sub.input_ids.repeat_interleave(3, dim=0)  # row i*3+d is copy d of sample i
    assert masked.shape == labels.shape == (1500, tokenizer.seq_len)
    candidate = labels != IGNORE_INDEX
    assert torch.equal(masked[~candidate], original[~candidate])
    assert torch.equal(labels[candidate], original[candidate])
    assert not torch.equal(masked[0::3], masked[1::3])  # the copies are masked independently


def test_same_generator_seed_same_masks(tokenizer, tokens):
    a = mask_tokens(tokens[:1000], tokenizer, torch.Generator().manual_seed(5), copies=2)
    b = mask_tokens(tokens[:1000], tokenizer, torch.Generator().manual_seed(5), copies=2)
    c = mask_tokens(tokens[:1000], tokenizer, torch.Generator().manual_seed(6), copies=2)
    assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])
    assert not torch.equal(a[1], c[1])


def test_five_percent_option(tokenizer, tokens):
    probs = candidate_probs(tokens, tokenizer, rate=0.05)
    regular = tokens.input_ids >= tokenizer.first_regular_id
    assert (probs[regular] == 0.05).all() and (probs[~regular] == 0).all()
    _, labels = mask_tokens(tokens, tokenizer, torch.Generator().manual_seed(3), rate=0.05)
    k = regular.sum().item()
    assert_binomial((labels != IGNORE_INDEX).sum().item(), k * 0.05, k * 0.05 * 0.95, "5% rate")


def test_bad_options_are_named(tokenizer, tokens):
    with pytest.raises(ValueError, match="copies must be >= 1, got 0"):
        mask_tokens(tokens[:2], tokenizer, torch.Generator(), copies=0)
    with pytest.raises(ValueError, match="rate must be in \\(0, 1\\], got 1.5"):
        mask_tokens(tokens[:2], tokenizer, torch.Generator(), rate=1.5)


def test_mask_loss_is_mean_cross_entropy_over_candidates_and_zero_without_any():
    torch.manual_seed(0)
    logits = torch.randn(2, 5, 7)
    labels = torch.full((2, 5), IGNORE_INDEX)
    labels[0, 1], labels[1, 3], labels[1, 4] = 2, 6, 0
    expected = torch.stack([F.cross_entropy(logits[0, 1], torch.tensor(2)),
                            F.cross_entropy(logits[1, 3], torch.tensor(6)),
                            F.cross_entropy(logits[1, 4], torch.tensor(0))]).mean()
    torch.testing.assert_close(mask_loss(logits, labels), expected)
    none = mask_loss(logits.requires_grad_(), torch.full((2, 5), IGNORE_INDEX))
    assert none.item() == 0.0
    none.backward()  # still differentiable, and the gradient is zero rather than NaN
    assert torch.equal(logits.grad, torch.zeros_like(logits))


def test_mask_loss_parts_split_the_candidates_into_vision_words_and_the_color_word(tokenizer):
    torch.manual_seed(0)
    red, door, vision = tokenizer.token_to_id["red"], tokenizer.token_to_id["door"], tokenizer.token_to_id["type:key"]
    labels = torch.tensor([vision, vision, red, door, red])
    segments = torch.tensor([0, 0, 1, 1, 1])
    logits = torch.randn(5, tokenizer.vocab_size)
    each = F.cross_entropy(logits, labels, reduction="none")
    parts = mask_loss_parts(logits, labels, segments, tokenizer.color_word_ids)
    torch.testing.assert_close(parts["vision"][0], each[:2].sum())
    torch.testing.assert_close(parts["words"][0], each[2:].sum())
    torch.testing.assert_close(parts["color_word"][0], each[2] + each[4])
    assert [parts[p][1].item() for p in ("vision", "words", "color_word")] == [2, 3, 2]
    # the split adds up to L_ml: vision and words pool to the mean over all candidates
    total = (parts["vision"][0] + parts["words"][0]) / (parts["vision"][1] + parts["words"][1])
    torch.testing.assert_close(total, mask_loss(logits, labels))
    assert sorted(tokenizer.vocab[i] for i in tokenizer.color_word_ids) == sorted(
        ["blue", "green", "grey", "purple", "red", "yellow"])


def test_candidate_positions_list_each_rows_candidates_in_order_then_padding():
    labels = torch.full((3, 6), IGNORE_INDEX)
    labels[0, [1, 4]] = 7
    labels[2, 5] = 9
    positions, valid = candidate_positions(labels)
    assert positions.shape == valid.shape == (3, 2)
    assert positions[0].tolist() == [1, 4] and valid[0].tolist() == [True, True]
    assert valid[1].tolist() == [False, False]
    assert positions[2, 0] == 5 and valid[2].tolist() == [True, False]
    assert labels.gather(1, positions)[valid].tolist() == [7, 7, 9]
    none, none_valid = candidate_positions(torch.full((2, 6), IGNORE_INDEX))
    assert none.shape == none_valid.shape == (2, 0)
