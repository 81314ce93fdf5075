"""Property tests (hypothesis): the tokenizer round-trips every valid input; masking keeps its invariants."""

import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from lambert_tutorial.envs import MAX_MISSION_WORDS, MISSION_WORDS
from lambert_tutorial.masking import IGNORE_INDEX, mask_tokens
from lambert_tutorial.tokenizer import COLORLESS_TYPES, N_VISION, Tokenizer

TOKENIZER = Tokenizer()
FAST = settings(max_examples=60, deadline=None, database=None)  # no example database kept between runs


@st.composite
def images(draw, batch: int) -> np.ndarray:
    """(B, 7, 7, 3) uint8 as MiniGrid makes them: any type and color, color 0 on empty and unseen cells."""
    types = draw(arrays(np.uint8, (batch, 7, 7), elements=st.integers(0, TOKENIZER.n_types - 1)))
    colors = draw(arrays(np.uint8, (batch, 7, 7), elements=st.integers(0, TOKENIZER.n_colors - 1)))
    colors[np.isin(types, COLORLESS_TYPES)] = 0
    state = draw(arrays(np.uint8, (batch, 7, 7)))  # the state channel is not tokenized: any value
    return np.stack([types, colors, state], axis=-1)


# 1..6 known words, with any spacing around and between them
missions = st.lists(st.sampled_from(MISSION_WORDS), min_size=1, max_size=MAX_MISSION_WORDS).flatmap(
    lambda words: st.lists(st.sampled_from([" ", "  ", "\t"]), min_size=len(words) + 1, max_size=len(words) + 1)
    .map(lambda gaps: gaps[0][1:] + "".join(w + g for w, g in zip(words, gaps[1:]))))


@st.composite
def observations(draw, max_batch: int = 6) -> tuple[np.ndarray, list[str]]:
    batch = draw(st.integers(0, max_batch))
    return draw(images(batch)), draw(st.lists(missions, min_size=batch, max_size=batch))


@FAST
@given(observations())
def test_any_valid_image_and_mission_round_trips_through_the_tokenizer(observation):
    image, mission = observation
    tokens = TOKENIZER.encode(image, mission)
    assert tokens.input_ids.shape == (len(mission), TOKENIZER.seq_len)
    np.testing.assert_array_equal(TOKENIZER.decode_vision(tokens.input_ids), image[..., :2])
    assert TOKENIZER.decode_words(tokens.input_ids) == [" ".join(m.split()) for m in mission]
    ids = tokens.input_ids
    assert (ids[:, 0] == TOKENIZER.cls_id).all() and (ids[:, N_VISION + 1] == TOKENIZER.sep_id).all()
    for row, m in zip(ids, mission):  # words, [SEP], then only [PAD]
        end = TOKENIZER.language_start + len(m.split())
        assert row[end] == TOKENIZER.sep_id and (row[end + 1:] == TOKENIZER.pad_id).all()
    assert torch.equal(tokens.pad_mask, ids == TOKENIZER.pad_id)


rates = st.one_of(st.none(), st.floats(0.01, 1.0))  # the paper's formula, or a fixed rate up to "every token"


@FAST
@given(observations(max_batch=4).filter(lambda o: len(o[1]) > 0), st.integers(0, 2**63 - 1), st.integers(1, 3),
       rates)
def test_masking_never_picks_specials_keeps_labels_and_reproduces_for_a_seed(observation, seed, copies, rate):
    tokens = TOKENIZER.encode(*observation)
    masked, labels = mask_tokens(tokens, TOKENIZER, torch.Generator().manual_seed(seed), copies, rate)
    again = mask_tokens(tokens, TOKENIZER, torch.Generator().manual_seed(seed), copies, rate)
    assert torch.equal(masked, again[0]) and torch.equal(labels, again[1])
    ids = tokens.input_ids.repeat_interleave(copies, dim=0)  # row i * copies + d is copy d of sample i
    assert masked.shape == labels.shape == ids.shape
    candidate = labels != IGNORE_INDEX
    specials = (ids == TOKENIZER.cls_id) | (ids == TOKENIZER.sep_id) | (ids == TOKENIZER.pad_id)
    assert not (candidate & specials).any()
    assert torch.equal(labels[candidate], ids[candidate])  # labels are the original ids
    assert torch.equal(masked[~candidate], ids[~candidate])  # only candidates change
    replaced = masked[candidate]
    assert ((replaced == TOKENIZER.mask_id) | (replaced >= TOKENIZER.first_regular_id)).all()
