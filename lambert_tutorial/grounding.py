"""Does the agent tie the mission's words to what it sees? Probes on observations of a random walk.

Two probes of the mission's color word ('fetch a *yellow* ball'): how much the policy moves when the word is
swapped for another color (`color_word_sensitivity`), and whether the mask-prediction head recovers the word
when it is masked and the named object is in view (`color_word_recovery`), which needs vision and language read
together: the word itself is gone, only the image shows which color the named kind of object has. Beside the head,
a reader blind to the kind (it guesses among the colors in view) says how much of that the colors alone give.
"""

from __future__ import annotations

import numpy as np
import torch
from minigrid.core.constants import COLOR_NAMES, COLOR_TO_IDX, OBJECT_TO_IDX

from lambert_tutorial.agents import cls_only
from lambert_tutorial.envs import N_ACTIONS, make_vector_env
from lambert_tutorial.tokenizer import N_VISION, TokenBatch, Tokenizer


def random_walk(env_ids: tuple[str, ...], n_obs: int, seed: int) -> tuple[np.ndarray, list[str]]:
    """`n_obs` observations of uniformly random actions: images (n_obs, 7, 7, 3) uint8 and their missions."""
    envs = make_vector_env(env_ids, 8 * len(env_ids))
    rng, obs, images, missions = np.random.default_rng(seed), envs.reset(seed), [], []
    while len(missions) < n_obs:
        images.append(obs["image"])
        missions += obs["mission"]
        obs = envs.step(rng.integers(0, N_ACTIONS, envs.num_envs)).obs
    envs.close()
    return np.concatenate(images)[:n_obs], missions[:n_obs]


def color_word_position(tokenizer: Tokenizer, mission: str) -> int:
    """Sequence position of the mission's color word: every mission ends '<color> <object>'."""
    return tokenizer.language_start + len(mission.split()) - 2


def _device(agent) -> torch.device:
    return next(agent.parameters(), torch.empty(0)).device  # (a scripted agent has no parameters)


def color_word_sensitivity(agent, tokenizer: Tokenizer, env_ids: tuple[str, ...], n_obs: int = 320,
                           seed: int = 1) -> dict:
    """How much the policy depends on the mission's color word: swap it for another color on observations of a
    random walk and measure the change of pi(.|o) (mean total variation; 0 for an agent blind to it), and, for a
    BERT, the [CLS] attention each layer gives the word (mean over heads)."""
    images, missions = random_walk(env_ids, n_obs, seed)
    rng = np.random.default_rng(seed)
    tokens = tokenizer.encode(images, missions)
    at = torch.tensor([color_word_position(tokenizer, m) for m in missions])
    original = torch.tensor([COLOR_NAMES.index(m.split()[-2]) for m in missions])
    another = (original + torch.from_numpy(rng.integers(1, len(COLOR_NAMES), n_obs))) % len(COLOR_NAMES)
    swapped = tokens.input_ids.clone()
    swapped[torch.arange(n_obs), at] = torch.tensor([tokenizer.token_to_id[c] for c in COLOR_NAMES])[another]
    device = _device(agent)
    with torch.no_grad():
        out = agent(tokens.to(device), need_weights=True)
        other = agent(tokenizer.from_ids(swapped).to(device))
    tv = 0.5 * (out.logits.softmax(-1) - other.logits.softmax(-1)).abs().sum(-1).mean()
    attention = [float(a[torch.arange(n_obs), :, 0, at.to(device)].mean()) for a in out.attentions or []]
    return {"policy_tv": float(tv), "cls_attention_by_layer": attention, "observations": n_obs}


def predict_masked(agent, tokens: TokenBatch, tokenizer: Tokenizer, positions: torch.Tensor) -> torch.Tensor:
    """The mask-prediction head's distribution over the vocabulary, (B, vocab), at `positions` (B,) once the
    token there is replaced by [MASK]. Only the lamBERT models have the head (w/o ML has it, never trained)."""
    rows = torch.arange(len(tokens))
    ids = tokens.input_ids.clone()
    ids[rows, positions] = tokenizer.mask_id
    device = _device(agent)
    with torch.no_grad():
        out = agent(tokenizer.from_ids(ids).to(device), need_mlm=True)
    if out.mlm_logits is None:
        raise ValueError(f"{type(agent).__name__} has no mask-prediction head; only the lamBERT models have one")
    return out.mlm_logits[rows.to(device), positions.to(device)].softmax(-1).cpu()


SCENERY = tuple(OBJECT_TO_IDX[t] for t in ("unseen", "empty", "wall", "floor"))  # cells that hold no object or door


def things_in_view(image: np.ndarray) -> np.ndarray:
    """(7, 7) bool: the cells of a view (7, 7, 3) that hold an object or a door."""
    return ~np.isin(image[..., 0], SCENERY)


def colors_in_view(image: np.ndarray) -> set[int]:
    """The colors (MiniGrid indices) of the objects and doors in a view (7, 7, 3)."""
    return set(image[..., 1][things_in_view(image)].tolist())


def kind_blind_accuracy(image: np.ndarray, mission: str) -> float:
    """How often a reader that ignores the named kind recovers the color word: it guesses uniformly among the colors
    of the objects and doors in view (among all six when there are none)."""
    seen, color = colors_in_view(image), COLOR_TO_IDX[mission.split()[-2]]
    if not seen:
        return 1 / len(COLOR_NAMES)
    return 1 / len(seen) if color in seen else 0.0


def another_kind_in_view(image: np.ndarray, mission: str) -> bool:
    """The view also shows an object or door of another kind and another color than the named one: there, only a
    reader that knows which kind the mission names can tell the two colors apart."""
    *_, color, kind = mission.split()
    other = things_in_view(image) & (image[..., 0] != OBJECT_TO_IDX[kind])
    return bool((other & (image[..., 1] != COLOR_TO_IDX[color])).any())


def named_object_in_view(image: np.ndarray, mission: str) -> bool:
    """The view (7, 7, 3) shows an object of the mission's type and color, and none of that type in another
    color: the masked color word can then be read off the image."""
    *_, color, kind = mission.split()
    of_kind = image[..., 0] == OBJECT_TO_IDX[kind]
    return bool(of_kind.any() and (image[..., 1][of_kind] == COLOR_TO_IDX[color]).all())


def color_word_recovery(agent, tokenizer: Tokenizer, env_ids: tuple[str, ...], n_obs: int = 2000,
                        seed: int = 2) -> dict:
    """Mask the mission's color word and ask the mask-prediction head for it, among the six color words:
    accuracy and mean probability of the true word, where the named object is in view (the image tells the
    answer) and where it is not (nothing does: chance is 1/6 by accuracy), and, among the first, where an object or
    door of another kind and color is in view too (`another_kind_in_view`). Each beside `kind_blind`, the accuracy
    of a reader that guesses among the colors in view (`kind_blind_accuracy`). A head that grounds words in the
    image does better in view than out of it; one that knows which kind is named beats the kind-blind reader where
    another kind is in view."""
    images, missions = random_walk(env_ids, n_obs, seed)
    tokens = tokenizer.encode(images, missions)
    at = torch.tensor([color_word_position(tokenizer, m) for m in missions])
    probs = predict_masked(agent, tokens, tokenizer, at)[:, [tokenizer.token_to_id[c] for c in COLOR_NAMES]]
    truth = torch.tensor([COLOR_NAMES.index(m.split()[-2]) for m in missions])
    correct = probs.argmax(1) == truth
    p_true = probs[torch.arange(n_obs), truth] / probs.sum(1)  # renormalised over the color words
    in_view = torch.tensor([named_object_in_view(i, m) for i, m in zip(images, missions)])
    beside = in_view & torch.tensor([another_kind_in_view(i, m) for i, m in zip(images, missions)])
    blind = torch.tensor([kind_blind_accuracy(i, m) for i, m in zip(images, missions)])
    mean = lambda values, where: float(values[where].float().mean()) if where.any() else float("nan")
    return {name: {"observations": int(where.sum()), "accuracy": mean(correct, where), "p_true": mean(p_true, where),
                   "kind_blind": mean(blind, where)}
            for name, where in (("in_view", in_view), ("not_in_view", ~in_view),
                                ("in_view_beside_another_kind", beside))}


def attention_peaks(agent, tokenizer: Tokenizer, env_ids: tuple[str, ...], layer: int = 1, n_obs: int = 1000,
                    seed: int = 3) -> dict:
    """Where each head's [CLS] attention of `layer` peaks (paper Fig. 6 describes type, color and word heads):
    per head, how often its most-attended type token is an object or door cell, its most-attended color token is
    the cell of the named object, and its most-attended word is the color word, each beside the rate a head
    attending uniformly at random would give (chance). Observations of a random walk; each rate counts only those
    where it can be hit (an object or door in view; the named object in view). A color head that peaks on objects
    and doors but not on the named one among them hits it at `random_object`: the rate of a head that peaks on a
    cell of a random object or door in view (the paper's "high only for the yellow ball" must beat it)."""
    images, missions = random_walk(env_ids, n_obs, seed)
    tokens = tokenizer.encode(images, missions)
    with torch.no_grad():
        tokens_there = tokens.to(_device(agent))  # the last layer computes only [CLS]'s row: a third less work, and
        # the layers before it exactly as in full
        row = agent(tokens_there, need_weights=True, read_out=cls_only(tokens_there)).attentions[layer][:, :, 0].cpu()
    n_cells = N_VISION // 2
    types = tokens.input_ids[:, 1:1 + n_cells] - tokenizer.type_offset  # (B, 49) MiniGrid indices, token order
    colors = tokens.input_ids[:, 1 + n_cells:1 + N_VISION] - tokenizer.color_offset  # color:none -> no real color
    thing = ~torch.isin(types, torch.tensor(SCENERY))  # (B, 49)
    named = torch.zeros_like(thing)
    for b, m in enumerate(missions):
        *_, color, kind = m.split()
        named[b] = (types[b] == OBJECT_TO_IDX[kind]) & (colors[b] == COLOR_TO_IDX[color])
    type_peak = row[:, :, 1:1 + n_cells].argmax(-1)  # (B, heads)
    color_peak = row[:, :, 1 + n_cells:1 + 2 * n_cells].argmax(-1)
    word_rows = torch.stack([row[b, :, tokenizer.language_start:tokenizer.language_start + len(m.split())].argmax(-1)
                             == len(m.split()) - 2 for b, m in enumerate(missions)])  # (B, heads)
    has_thing, has_named = thing.any(1), named.any(1)
    hit = lambda where, peak: where.gather(1, peak)  # (B, heads): is the peak cell one of `where`
    return {
        "layer": layer + 1,
        "type_on_object_or_door": {"per_head": hit(thing, type_peak)[has_thing].float().mean(0).tolist(),
                                   "chance": float(thing[has_thing].float().mean()),
                                   "observations": int(has_thing.sum())},
        "color_on_named_object": {"per_head": hit(named, color_peak)[has_named].float().mean(0).tolist(),
                                  "chance": float(named[has_named].float().mean()),
                                  "random_object": float((named.sum(1) / thing.sum(1).clamp(min=1))[has_named].mean()),
                                  "observations": int(has_named.sum())},
        "word_on_color_word": {"per_head": word_rows.float().mean(0).tolist(),
                               "chance": float(np.mean([1 / len(m.split()) for m in missions])),
                               "observations": n_obs},
    }
