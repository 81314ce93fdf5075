import numpy as np
import pytest
import torch

from lambert_tutorial.envs import MISSION_WORDS
from lambert_tutorial.tokenizer import N_VISION, Tokenizer


def test_decoding_vision_tokens_gives_back_type_and_color_channels(tokenizer, real_observations):
    images, missions = real_observations
    tokens = tokenizer.encode(images, missions)
    np.testing.assert_array_equal(tokenizer.decode_vision(tokens.input_ids), images[..., :2])
    assert tokenizer.decode_words(tokens.input_ids) == missions


def test_layout_lengths_segments_positions_and_pad_mask(tokenizer):
    images = np.zeros((2, 7, 7, 3), np.uint8)
    images[..., 0] = 1  # all empty
    tokens = tokenizer.encode(images, ["get a red key", "you must fetch a grey ball"])
    length = 1 + 98 + 1 + 6 + 1
    assert tokenizer.seq_len == length
    for t in (tokens.input_ids, tokens.segment_ids, tokens.position_ids, tokens.pad_mask):
        assert t.shape == (2, length)
    ids = tokens.input_ids
    assert (ids[:, 0] == tokenizer.cls_id).all() and (ids[:, 99] == tokenizer.sep_id).all()
    assert ids[0, 104] == tokenizer.sep_id and (ids[0, 105:] == tokenizer.pad_id).all()  # 4 words, then 2 PAD
    assert ids[1, 106] == tokenizer.sep_id and not tokens.pad_mask[1].any()  # 6 words fill the sequence
    assert tokens.pad_mask[0].tolist() == [False] * 105 + [True] * 2
    assert (tokens.segment_ids[:, :100] == 0).all() and (tokens.segment_ids[:, 100:] == 1).all()
    assert (tokens.position_ids == torch.arange(length)).all()


def test_vision_tokens_are_channel_major_in_picture_order(tokenizer):
    images = np.zeros((1, 7, 7, 3), np.uint8)
    images[..., 0] = 1
    images[0, 2, 5] = (6, 4, 0)  # MiniGrid [x=2, y=5]: a yellow ball
    ids = tokenizer.encode(images, ["get a yellow ball"]).input_ids[0, 1:1 + N_VISION]
    k = 5 * 7 + 2  # row y=5, column x=2
    assert tokenizer.describe(int(ids[k])) == "type:ball"
    assert tokenizer.describe(int(ids[49 + k])) == "color:yellow"
    assert tokenizer.describe(int(ids[49])) == "color:none"  # empty cells have no color, not "red"


def test_vocabulary_covers_all_three_tasks(tokenizer):
    for word in MISSION_WORDS:
        assert word in tokenizer.token_to_id
    assert len(set(tokenizer.vocab)) == tokenizer.vocab_size


def test_unknown_word_is_named(tokenizer):
    with pytest.raises(ValueError, match="unknown word 'banana'"):
        tokenizer.encode(np.ones((1, 7, 7, 3), np.uint8), ["go to the banana"])


def test_token_names_are_not_words(tokenizer):
    with pytest.raises(ValueError, match=r"unknown word '\[MASK\]'"):
        tokenizer.encode(np.ones((1, 7, 7, 3), np.uint8), ["go to the [MASK]"])


def test_empty_and_too_long_missions(tokenizer):
    image = np.ones((1, 7, 7, 3), np.uint8)
    with pytest.raises(ValueError, match="mission is empty"):
        tokenizer.encode(image, ["  "])
    with pytest.raises(ValueError, match="7 words, more than max_words=6"):
        tokenizer.encode(image, ["go go go go go go go"])


@pytest.mark.parametrize("images", [
    np.ones((7, 7, 3), np.uint8),
    np.ones((2, 5, 5, 3), np.uint8),
    np.ones((2, 7, 7, 2), np.uint8),
    np.ones((2, 7, 7, 3), np.int64),
])
def test_wrong_image_shape_or_dtype_says_what_was_expected(tokenizer, images):
    with pytest.raises(ValueError, match=r"expected images of shape \(B, 7, 7, 3\) and dtype uint8, got shape"):
        tokenizer.encode(images, ["get a red key"] * 2)


def test_index_out_of_range_and_count_mismatch(tokenizer):
    image = np.ones((1, 7, 7, 3), np.uint8)
    image[0, 0, 0, 1] = 6
    with pytest.raises(ValueError, match="color index 6 out of range"):
        tokenizer.encode(image, ["get a red key"])
    with pytest.raises(ValueError, match="got 1 images but 2 missions"):
        tokenizer.encode(np.ones((1, 7, 7, 3), np.uint8), ["get a red key"] * 2)


def blank(batch: int = 1) -> np.ndarray:
    image = np.zeros((batch, 7, 7, 3), np.uint8)
    image[..., 0] = 1  # empty cells
    return image


def with_value(channel: int, value: int) -> np.ndarray:
    image = blank()
    image[0, 2, 3, channel] = value
    return image


@pytest.mark.parametrize("images, missions, error, message", [
    (blank(), ["go to the golden ball"], ValueError, "unknown word 'golden' in mission 'go to the golden ball'"),
    (blank(), ["[SEP]"], ValueError, "unknown word '[SEP]'"),  # token names are not words
    (blank(), [""], ValueError, "mission is empty"),
    (blank(), ["  "], ValueError, "mission is empty"),
    (blank(), ["go fetch a red ball ball ball"], ValueError, "has 7 words, more than max_words=6"),
    (blank(), [None], TypeError, "missions must be strings, got NoneType None"),
    (blank(), "get a red key", TypeError, "a list of B strings, got the single string 'get a red key'"),
    (blank(2), ["get a red key"], ValueError, "got 2 images but 1 missions"),
    (blank()[:, :6], ["get a red key"], ValueError, "shape (B, 7, 7, 3) and dtype uint8, got shape (1, 6, 7, 3)"),
    (blank()[0], ["get a red key"], ValueError, "got shape (7, 7, 3)"),
    (blank().astype(np.float32), ["get a red key"], ValueError, "got shape (1, 7, 7, 3) and dtype float32"),
    (with_value(0, 11), ["get a red key"], ValueError, "object index 11 out of range 0..10 (in images[..., 0])"),
    (with_value(1, 6), ["get a red key"], ValueError, "color index 6 out of range 0..5 (in images[..., 1])"),
])
def test_a_bad_observation_is_refused_naming_the_bad_value(images, missions, error, message):
    with pytest.raises(error) as info:
        Tokenizer().encode(images, missions)
    assert message in str(info.value)
