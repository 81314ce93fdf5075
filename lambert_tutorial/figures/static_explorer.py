"""The explorer for a browser with no Python behind it: a fixed set of scenes, each played by the multitask lamBERT
and w/o ML under its own mission and under every other mission that names a thing in it, recorded step by step
(`recording.record_episode`) into one data file that a page of plain JavaScript draws (site/_extra/explorer/).

Per step the file holds the frame (a PNG), the view's place on it, the action, pi(.|o), V(o) and the [CLS] row of
attention of every layer and head over the 98 view tokens and the mission's words. The attention weights are kept
as 16-bit fixed point (a weight w as round(w * 65535)): within 8e-6 of the library's float32, at a third of the
size of floats written out in JSON.
"""

from __future__ import annotations

import base64
import io
import json
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.image import imsave

from lambert_tutorial.envs import ACTION_NAMES, FETCH, GOTO_DOOR, make_env, scene_things, verb_phrase
from lambert_tutorial.figures.recording import NamedAgent, Recording, load_named_agent, record_episode
from lambert_tutorial.runs.directory import RunDir
from lambert_tutorial.tokenizer import LANGUAGE_START, N_VISION

SCENE_SEEDS = tuple(range(6))  # six scenes of each task
TASKS = (GOTO_DOOR, FETCH)
MODELS = ("lambert", "lambert-noml")
MAX_STEPS = 20  # a trained agent ends these 5x5 tasks in a few steps; an untrained one is cut here
FIXED_POINT = 65535  # attention weights in [0, 1] as uint16
DATA_FILE = "explorer-data.json"
SIZE_BUDGET = 5_000_000  # bytes: the page loads the whole file at once


def scene_missions(env_id: str, seed: int) -> tuple[str, list[str]]:
    """(the scene's own mission, every mission naming a door or object of the scene with its verb phrase), the
    scene's own first."""
    env = make_env(env_id)
    obs, _ = env.reset(seed=seed)
    own = obs["mission"]
    phrase = verb_phrase(own)
    named = [f"{phrase} {color} {kind}" for color, kind, _ in scene_things(env)]
    env.close()
    return own, [own] + [m for m in dict.fromkeys(named) if m != own]


def _png(frame: np.ndarray) -> str:
    out = io.BytesIO()
    imsave(out, frame, format="png")
    return base64.b64encode(out.getvalue()).decode()


def _fixed_point(weights: np.ndarray) -> str:
    """uint16 fixed point, little-endian, base64: the page reads it as a Uint16Array."""
    return base64.b64encode(np.round(weights * FIXED_POINT).astype("<u2").tobytes()).decode()


def cls_attention(rec: Recording) -> np.ndarray:
    """(T, layers, heads, 98 + words): the [CLS] row of every layer and head over the view tokens and the words."""
    rows = rec.cls_rows
    return np.concatenate([rows[..., 1:N_VISION + 1], rows[..., LANGUAGE_START:LANGUAGE_START + len(rec.words)]], -1)


def episode_record(rec: Recording) -> dict:
    """One played episode as the page reads it."""
    return {"mission": rec.mission, "rewarded": rec.rewarded, "rewards": [round(float(r), 4) for r in rec.rewards],
            "actions": rec.actions.tolist(), "frames": [_png(f) for f in rec.frames],
            "view_boxes": rec.view_boxes.tolist(), "probs": np.round(rec.probs, 5).tolist(),
            "values": np.round(rec.values, 5).tolist(), "attention": _fixed_point(cls_attention(rec))}


def record_scenes(agents: Sequence[NamedAgent], tasks: Sequence[str] = TASKS,
                  seeds: Sequence[int] = SCENE_SEEDS, max_steps: int = MAX_STEPS) -> dict:
    """Every scene under each of its missions, played by every agent with its sampled policy (seeded by the scene
    and the mission, as in the explorer), into the page's data."""
    scenes = []
    for env_id in tasks:
        for seed in seeds:
            own, missions = scene_missions(env_id, seed)
            played = {a.label: [episode_record(record_episode(
                a.agent, a.tokenizer, env_id, seed, mission=own, instruction=None if m == own else m,
                max_steps=max_steps, greedy=False)) for m in missions] for a in agents}
            scenes.append({"task": env_id, "seed": seed, "mission": own, "missions": missions, "played": played})
    first = agents[0].agent.encoder.layers
    return {"models": [{"label": a.label, "source": a.source, "trained": a.trained} for a in agents],
            "layers": len(first), "heads": first[0].attention.n_heads, "fixed_point": FIXED_POINT,
            "actions": list(ACTION_NAMES), "scenes": scenes}


def export(runs: Path, out: Path, seed: int = 0) -> Path:
    """Record the scenes with the sweep's multitask lamBERT and w/o ML of `seed` and write the page's data file,
    whole or not at all; refuses a file over the size budget."""
    from lambert_tutorial.runs.files import atomic_write

    agents = [load_named_agent(RunDir.of(runs, "multitask", model, seed).path, model, seed=k,
                               shown_as=f"multitask/{model}/seed{seed}") for k, model in enumerate(MODELS)]
    text = json.dumps(record_scenes(agents), separators=(",", ":"))
    if len(text) > SIZE_BUDGET:
        raise ValueError(f"the explorer's data would be {len(text):,} bytes, over its budget of {SIZE_BUDGET:,}")
    path = Path(out) / DATA_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda f: f.write(text.encode()))
    return path
