"""The grounding probes: the masked color word is recovered by a head that reads the image, and not by chance, and
the kind-blind reader that a head must beat to show it knows which kind the noun names."""

import numpy as np
import pytest
import torch
from minigrid.core.constants import COLOR_TO_IDX, IDX_TO_COLOR, OBJECT_TO_IDX
from torch import nn

from lambert_tutorial.agents import AgentOutput, make_agent
from lambert_tutorial.config import quick
from lambert_tutorial.envs import FETCH, GOTO_DOOR, N_ACTIONS
from lambert_tutorial.grounding import (another_kind_in_view, color_word_position, color_word_recovery,
                                       kind_blind_accuracy, named_object_in_view, predict_masked)
from lambert_tutorial.tokenizer import N_CELLS, Tokenizer

TASKS = (FETCH, GOTO_DOOR)


class ImageReadingHead(nn.Module):
    """A scripted mask-prediction head: at a masked color word, the color of the view's first object of the
    mission's type (its object word is still there); uniform where there is none."""

    def __init__(self, tokenizer: Tokenizer):
        super().__init__()
        self.tokenizer = tokenizer

    def forward(self, tokens, need_mlm=False, need_weights=False, read_out=None) -> AgentOutput:
        tok, ids = self.tokenizer, tokens.input_ids
        mlm = torch.zeros(*ids.shape, tok.vocab_size)
        for b, row in enumerate(ids):
            (at,) = torch.nonzero(row == tok.mask_id)[:, 0].tolist()
            kind = f"type:{tok.vocab[int(row[at + 1])]}"  # the word after the color: the object's type
            cells = torch.nonzero(row[1:1 + N_CELLS] == tok.token_to_id[kind])[:, 0]
            if len(cells):
                color = tok.vocab[int(row[1 + N_CELLS + cells[0]])].removeprefix("color:")
                mlm[b, at, tok.token_to_id[color]] = 30.0
        return AgentOutput(logits=torch.zeros(len(ids), N_ACTIONS), value=torch.zeros(len(ids)), mlm_logits=mlm)


def view_with(*objects) -> np.ndarray:
    """A 7x7 view of empty cells holding (x, y, type, color) objects."""
    image = np.zeros((7, 7, 3), dtype=np.uint8)
    image[..., 0] = OBJECT_TO_IDX["empty"]
    for x, y, kind, color in objects:
        image[x, y] = OBJECT_TO_IDX[kind], COLOR_TO_IDX[color], 0
    return image


def test_the_named_object_is_in_view_only_when_the_image_settles_its_color():
    mission = "fetch a yellow ball"
    assert named_object_in_view(view_with((1, 2, "ball", "yellow"), (4, 4, "key", "green")), mission)
    assert not named_object_in_view(view_with((4, 4, "key", "yellow")), mission)  # no ball
    assert not named_object_in_view(view_with((1, 2, "ball", "yellow"), (3, 3, "ball", "red")), mission)  # which?
    assert not named_object_in_view(view_with((1, 2, "ball", "blue")), mission)


def test_the_kind_blind_reader_guesses_among_the_colors_of_the_objects_and_doors_in_view():
    mission = "fetch a yellow ball"
    two = view_with((1, 2, "ball", "yellow"), (4, 4, "key", "green"), (0, 0, "wall", "grey"))
    assert kind_blind_accuracy(two, mission) == 0.5 and another_kind_in_view(two, mission)  # walls are no guess
    assert kind_blind_accuracy(view_with((1, 2, "ball", "yellow"), (4, 4, "key", "yellow")), mission) == 1.0
    assert kind_blind_accuracy(view_with((1, 2, "ball", "blue")), mission) == 0.0
    assert kind_blind_accuracy(view_with(), mission) == pytest.approx(1 / len(IDX_TO_COLOR))
    assert not another_kind_in_view(view_with((1, 2, "ball", "yellow"), (4, 4, "key", "yellow")), mission)  # one color
    assert not another_kind_in_view(view_with((1, 2, "ball", "yellow"), (3, 3, "ball", "red")), mission)  # one kind


def test_predict_masked_masks_the_asked_position_and_returns_a_distribution():
    tokenizer = Tokenizer()
    missions = ["fetch a yellow ball", "go to the red door"]
    tokens = tokenizer.encode(np.stack([view_with((1, 2, "ball", "yellow")), view_with((0, 0, "door", "red"))]),
                              missions)
    at = torch.tensor([color_word_position(tokenizer, m) for m in missions])
    assert [tokenizer.vocab[int(tokens.input_ids[i, p])] for i, p in enumerate(at)] == ["yellow", "red"]
    probs = predict_masked(ImageReadingHead(tokenizer), tokens, tokenizer, at)
    assert probs.shape == (2, tokenizer.vocab_size)
    torch.testing.assert_close(probs.sum(1), torch.ones(2))
    assert [tokenizer.vocab[int(i)] for i in probs.argmax(1)] == ["yellow", "red"]
    assert int(tokens.input_ids[0, at[0]]) == tokenizer.token_to_id["yellow"]  # the caller's tokens untouched


def test_a_head_that_reads_the_image_recovers_the_word_in_view_and_an_untrained_one_is_at_chance():
    tokenizer = Tokenizer()
    reads = color_word_recovery(ImageReadingHead(tokenizer), tokenizer, TASKS, n_obs=400)
    assert reads["in_view"]["observations"] > 40 and reads["not_in_view"]["observations"] > 40
    assert reads["in_view"]["accuracy"] == 1.0 and reads["in_view"]["p_true"] == pytest.approx(1.0)
    beside = reads["in_view_beside_another_kind"]  # two colors in view at least: the kind-blind reader at 1/2 or less
    assert beside["observations"] > 10 and beside["accuracy"] == 1.0 and beside["kind_blind"] <= 0.5
    assert reads["in_view"]["kind_blind"] > beside["kind_blind"]
    torch.manual_seed(0)
    untrained = color_word_recovery(make_agent(quick("multitask", "lambert").model, tokenizer).eval(), tokenizer,
                                    TASKS, n_obs=400)
    for where in ("in_view", "not_in_view"):
        assert untrained[where]["p_true"] == pytest.approx(1 / len(IDX_TO_COLOR), abs=0.05)


def test_a_model_without_the_head_is_refused_by_name():
    tokenizer = Tokenizer()
    tokens = tokenizer.encode(view_with()[None], ["go to the red door"])
    with pytest.raises(ValueError, match="CnnGruAgent has no mask-prediction head"):
        predict_masked(make_agent(quick("scratch", "cnn-gru").model, tokenizer), tokens, tokenizer,
                       torch.tensor([color_word_position(tokenizer, "go to the red door")]))
