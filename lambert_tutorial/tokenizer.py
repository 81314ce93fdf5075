"""Tokens of a MiniGrid observation: [CLS] 49 type + 49 color [SEP] mission words [SEP] [PAD].. (paper sec. 3.2.1)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from minigrid.core.constants import IDX_TO_COLOR, IDX_TO_OBJECT, OBJECT_TO_IDX

from lambert_tutorial.envs import MAX_MISSION_WORDS, MISSION_WORDS, VIEW_SIZE

SPECIAL_TOKENS = ("[PAD]", "[CLS]", "[SEP]", "[MASK]")
N_CELLS = VIEW_SIZE * VIEW_SIZE
N_VISION = 2 * N_CELLS  # type map then color map, channel-major
LANGUAGE_START = N_VISION + 2  # after [CLS], the 98 vision tokens and [SEP]: the first word
# MiniGrid encodes "unseen" and "empty" cells with color 0, which is also red. Their color carries no
# information, so they get their own token "color:none" instead of pretending to be red.
COLORLESS_TYPES = (OBJECT_TO_IDX["unseen"], OBJECT_TO_IDX["empty"])


@dataclass
class TokenBatch:
    """A batch of token sequences, every tensor (B, L)."""

    input_ids: torch.Tensor  # long
    segment_ids: torch.Tensor  # long: 0 = vision part ([CLS] .. first [SEP]), 1 = language part
    position_ids: torch.Tensor  # long: 0..L-1
    pad_mask: torch.Tensor  # bool: True at [PAD]

    def __len__(self) -> int:
        return self.input_ids.shape[0]

    def to(self, device: torch.device | str) -> TokenBatch:
        return TokenBatch(*(t.to(device) for t in (self.input_ids, self.segment_ids, self.position_ids, self.pad_mask)))

    def __getitem__(self, index) -> TokenBatch:
        return TokenBatch(self.input_ids[index], self.segment_ids[index], self.position_ids[index], self.pad_mask[index])


class Tokenizer:
    """One shared vocabulary: specials, object types, colors (+ 'none'), the mission words of all tasks."""

    def __init__(self, words: Sequence[str] = MISSION_WORDS, max_words: int = MAX_MISSION_WORDS):
        self.n_types = len(IDX_TO_OBJECT)
        self.n_colors = len(IDX_TO_COLOR)
        types = [f"type:{IDX_TO_OBJECT[i]}" for i in range(self.n_types)]
        colors = [f"color:{IDX_TO_COLOR[i]}" for i in range(self.n_colors)] + ["color:none"]
        self.vocab = list(SPECIAL_TOKENS) + types + colors + list(words)
        self.token_to_id = {t: i for i, t in enumerate(self.vocab)}
        self.pad_id, self.cls_id, self.sep_id, self.mask_id = range(len(SPECIAL_TOKENS))
        self.first_regular_id = len(SPECIAL_TOKENS)  # ids below are specials, never masked or sampled
        self.type_offset = len(SPECIAL_TOKENS)
        self.color_offset = self.type_offset + self.n_types
        self.color_none_id = self.color_offset + self.n_colors
        self.word_offset = self.color_none_id + 1
        self.color_word_ids = torch.tensor([self.token_to_id[w] for w in words if w in IDX_TO_COLOR.values()])
        self.max_words = max_words
        self.seq_len = 1 + N_VISION + 1 + max_words + 1
        self.language_start = LANGUAGE_START
        self._language_rows: dict[str, torch.Tensor] = {}
        self._segment = torch.zeros(self.seq_len, dtype=torch.long)
        self._segment[N_VISION + 2:] = 1  # words, closing [SEP] and padding belong to the language part
        self._colorless = np.zeros(256, dtype=bool)
        self._colorless[list(COLORLESS_TYPES)] = True

    @property
    def vocab_size(self) -> int:
        return len(self.vocab)

    def encode(self, images: np.ndarray, missions: Sequence[str]) -> TokenBatch:
        """Tokenize a batch: images (B, 7, 7, 3) uint8 as MiniGrid gives them, B mission strings."""
        vision = self.vision_ids(images)  # (B, 98)
        if isinstance(missions, str):  # len() of one string would count its characters
            raise TypeError(f"missions must be a list of B strings, got the single string {missions!r}")
        not_str = [m for m in missions if not isinstance(m, str)]
        if not_str:
            raise TypeError(f"missions must be strings, got {type(not_str[0]).__name__} {not_str[0]!r}")
        if len(missions) != len(vision):
            raise ValueError(f"got {len(vision)} images but {len(missions)} missions")
        ids = torch.full((len(vision), self.seq_len), self.pad_id, dtype=torch.long)
        ids[:, 0] = self.cls_id
        ids[:, 1:N_VISION + 1] = torch.from_numpy(vision)
        ids[:, N_VISION + 1] = self.sep_id
        if len(missions):  # (an empty batch has no rows to stack)
            ids[:, self.language_start:] = torch.stack([self.language_row(m) for m in missions])
        return self.from_ids(ids)

    def from_ids(self, input_ids: torch.Tensor) -> TokenBatch:
        """The full batch for token ids (B, L): segments and positions are fixed by the layout, PAD by the ids."""
        batch = input_ids.shape[0]
        device = input_ids.device
        return TokenBatch(
            input_ids=input_ids,
            segment_ids=self._segment.to(device).expand(batch, -1),
            position_ids=torch.arange(self.seq_len, device=device).expand(batch, -1),
            pad_mask=input_ids == self.pad_id,
        )

    def vision_ids(self, images: np.ndarray) -> np.ndarray:
        """(B, 7, 7, 3) uint8 -> (B, 98) token ids; cell k = row * 7 + col of the view (agent at row 6, col 3)."""
        images = np.asarray(images)
        if images.ndim != 4 or images.shape[1:] != (VIEW_SIZE, VIEW_SIZE, 3) or images.dtype != np.uint8:
            raise ValueError(
                f"expected images of shape (B, {VIEW_SIZE}, {VIEW_SIZE}, 3) and dtype uint8, "
                f"got shape {images.shape} and dtype {images.dtype}"
            )
        # MiniGrid indexes the view as [x, y]; transpose so token k = y * 7 + x reads like the picture.
        types = images[..., 0].transpose(0, 2, 1).reshape(len(images), N_CELLS)
        colors = images[..., 1].transpose(0, 2, 1).reshape(len(images), N_CELLS)
        for name, values, size, c in (("object", types, self.n_types, 0), ("color", colors, self.n_colors, 1)):
            if values.max(initial=0) >= size:
                raise ValueError(f"{name} index {values.max()} out of range 0..{size - 1} (in images[..., {c}])")
        color_ids = np.where(self._colorless[types], self.color_none_id, self.color_offset + colors)
        return np.concatenate([self.type_offset + types, color_ids], axis=1).astype(np.int64)

    def language_row(self, mission: str) -> torch.Tensor:
        """The language part of a sequence: word ids, [SEP], [PAD].. (cached: the set of missions is small)."""
        row = self._language_rows.get(mission)
        if row is None:
            row = torch.full((self.max_words + 1,), self.pad_id, dtype=torch.long)
            words = self.word_ids(mission) + [self.sep_id]
            row[:len(words)] = torch.tensor(words)
            self._language_rows[mission] = row
        return row

    def word_ids(self, mission: str) -> list[int]:
        """Token ids of a mission's words; ValueError naming an unknown word."""
        words = mission.split()
        if not words:
            raise ValueError("mission is empty")
        if len(words) > self.max_words:
            raise ValueError(f"mission {mission!r} has {len(words)} words, more than max_words={self.max_words}")
        unknown = [w for w in words if w not in self.token_to_id or self.token_to_id[w] < self.word_offset]
        if unknown:
            raise ValueError(f"unknown word {unknown[0]!r} in mission {mission!r}")
        return [self.token_to_id[w] for w in words]

    def decode_vision(self, input_ids: torch.Tensor) -> np.ndarray:
        """Token ids (B, L) -> (B, 7, 7, 2) uint8 type and color channels in MiniGrid's [x, y] layout."""
        vision = input_ids[:, 1:N_VISION + 1].cpu().numpy()
        types = vision[:, :N_CELLS] - self.type_offset
        colors = np.where(vision[:, N_CELLS:] == self.color_none_id, 0, vision[:, N_CELLS:] - self.color_offset)
        grid = np.stack([types, colors], axis=-1).reshape(len(vision), VIEW_SIZE, VIEW_SIZE, 2)  # (B, y, x, 2)
        return grid.transpose(0, 2, 1, 3).astype(np.uint8)  # (B, x, y, 2)

    def decode_words(self, input_ids: torch.Tensor) -> list[str]:
        """Token ids (B, L) -> the mission strings."""
        language = input_ids[:, self.language_start:].tolist()
        return [" ".join(self.vocab[i] for i in row if i >= self.word_offset) for row in language]

    def shared_embedding_ids(self) -> torch.Tensor:
        """(vocab,) the id whose embedding each token uses when words share the vision tokens' embeddings.

        A color word ('red') maps to its color token ('color:red'), an object word ('door') to its type token
        ('type:door'); every other token maps to itself.
        """
        ids = torch.arange(self.vocab_size)
        for word in self.vocab[self.word_offset:]:
            for twin in (f"color:{word}", f"type:{word}"):
                if twin in self.token_to_id:
                    ids[self.token_to_id[word]] = self.token_to_id[twin]
        return ids

    def describe(self, token_id: int) -> str:
        """Human-readable name of a token id."""
        return self.vocab[token_id]
