"""The attention explorer: record an episode with every layer's attention, then browse it with widgets."""

from __future__ import annotations

from collections import defaultdict
from contextlib import contextmanager
from dataclasses import dataclass
from html import escape
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from minigrid.core.actions import Actions

try:
    import ipywidgets as widgets
except ImportError:  # recording works without widgets (e.g. for `figures`); only Explorer needs them
    widgets = None

from lambert_tutorial.envs import FETCH, GOTO_DOOR, GOTO_OBJECT, make_env, task_name
from lambert_tutorial.evaluate import load_run
from lambert_tutorial.attention_plots import explorer_view, split_cls_row
from lambert_tutorial.plots import figure_png
from lambert_tutorial.runtime import resolve_device
from lambert_tutorial.tokenizer import Tokenizer

ACTION_NAMES = tuple(a.name for a in Actions)  # left, right, forward, pickup, drop, toggle, done
ALL_HEADS = -1  # the head selector's value for "all heads"


@dataclass
class Recording:
    """One episode as the agent saw it; index t is the observation on which action t was taken."""

    env_id: str
    mission: str  # the same at every step
    seed: int  # the reset seed that gave this mission
    frames: np.ndarray  # (T, H, W, 3) uint8: MiniGrid's rgb render of the whole grid
    views: np.ndarray  # (T, 7*32, 7*32, 3) uint8: the agent's view as the tokens read it (agent at bottom centre)
    view_boxes: np.ndarray  # (T, 4) int: x0, y0, x1, y1 pixels of the view on the frame, clipped to it
    images: np.ndarray  # (T, 7, 7, 3) uint8: the observations
    input_ids: np.ndarray  # (T, L)
    attentions: np.ndarray  # (T, layers, heads, L, L) float32
    actions: np.ndarray  # (T,)
    rewards: np.ndarray  # (T,) reward after each action

    def __len__(self) -> int:
        return len(self.actions)

    @property
    def words(self) -> list[str]:
        return self.mission.split()

    @property
    def cls_rows(self) -> np.ndarray:
        """[CLS] attention rows: (T, layers, heads, L)."""
        return self.attentions[:, :, :, 0, :]


def load_agent(path: str | Path, device: str = "cpu") -> tuple[torch.nn.Module, Tokenizer]:
    """A trained agent and its tokenizer from a run directory or its checkpoint.pt / weights.pt."""
    path = Path(path)
    run = path.parent if path.suffix == ".pt" else path
    _, agent, tokenizer = load_run(run, resolve_device(device))
    return agent, tokenizer


def reset_to_mission(env: gym.Env, seed: int, mission: str | None, max_tries: int) -> tuple[dict, int]:
    """Reset with seeds seed, seed + 1, .. until the env's mission is `mission` (None: the first one)."""
    for s in range(seed, seed + max_tries):
        obs, _ = env.reset(seed=s)
        if mission is None or obs["mission"] == mission:
            return obs, s
    raise ValueError(f"mission {mission!r} did not come up in {max_tries} resets of {env.spec.id} "
                     f"(seeds {seed}..{seed + max_tries - 1}); check that this task has such a mission")


def view_box(env: gym.Env) -> np.ndarray:
    """Pixel box (x0, y0, x1, y1) of the agent's view on the rgb frame, clipped to the grid."""
    base = env.unwrapped
    box = np.array(base.get_view_exts(), dtype=np.int64) * base.tile_size  # cells -> pixels
    size = np.array([base.width, base.height] * 2) * base.tile_size
    return np.clip(box, 0, size)  # the 7x7 view may reach past a small grid's walls


@contextmanager
def _evaluating(agent: torch.nn.Module):
    """Eval mode (no dropout) while recording, restoring the agent's mode afterwards."""
    was_training = agent.training
    agent.eval()
    try:
        yield
    finally:
        agent.train(was_training)


def _act(agent, tokenizer: Tokenizer, obs: dict, greedy: bool, generator: torch.Generator):
    """One forward pass with weights -> (action, input_ids (L,), attentions (layers, heads, L, L))."""
    tokens = tokenizer.encode(obs["image"][None], [obs["mission"]])
    device = next(agent.parameters()).device
    with torch.inference_mode():
        out = agent(tokens.to(device), need_weights=True)
    if not out.attentions:
        raise ValueError(f"{type(agent).__name__} returns no attention weights; the explorer needs a lamBERT agent")
    probs = out.logits[0].softmax(-1).cpu()
    action = int(probs.argmax()) if greedy else int(torch.multinomial(probs, 1, generator=generator))
    attentions = torch.stack([a[0] for a in out.attentions]).float().cpu().numpy()  # (layers, heads, L, L)
    return action, tokens.input_ids[0].numpy(), attentions


def record_episode(agent: torch.nn.Module, tokenizer: Tokenizer, env_id: str, seed: int = 0,
                   mission: str | None = None, max_steps: int | None = None, greedy: bool = True,
                   max_tries: int = 500) -> Recording:
    """Play one episode (greedy or sampled) and keep frames, views, tokens and every layer's attention."""
    if max_steps is not None and max_steps < 1:
        raise ValueError(f"max_steps must be at least 1 (or None for the task's limit), got {max_steps}")
    if mission is not None:
        tokenizer.word_ids(mission)  # an unknown word fails here, named
    env = make_env(env_id, render_mode="rgb_array")
    obs, seed = reset_to_mission(env, seed, mission, max_tries)
    generator = torch.Generator().manual_seed(seed)
    base, steps = env.unwrapped, defaultdict(list)
    with _evaluating(agent):
        for _ in range(max_steps or base.max_steps):
            action, ids, attentions = _act(agent, tokenizer, obs, greedy, generator)
            for key, value in [("frames", env.render()), ("views", base.get_pov_render(base.tile_size)),
                               ("view_boxes", view_box(env)), ("images", obs["image"]), ("input_ids", ids),
                               ("attentions", attentions), ("actions", action)]:
                steps[key].append(value)
            obs, reward, terminated, truncated, _ = env.step(action)
            steps["rewards"].append(float(reward))
            if terminated or truncated:
                break
    env.close()
    return Recording(env_id, obs["mission"], seed, **{key: np.stack(values) for key, values in steps.items()})


class Explorer:
    """Widgets over a Recording (step + play, layer, head, overlay); drawing is attention_plots.explorer_view.

    Given an agent and tokenizer it also records new episodes (task, mission, seed, "record"), with
    `record_options` passed on to record_episode (e.g. max_steps, greedy).
    `drawn` holds the arrays of the figure last drawn, for tests and for a reader's own plots.
    """

    def __init__(self, recording: Recording, agent: torch.nn.Module | None = None,
                 tokenizer: Tokenizer | None = None, layer: int = 1, dpi: int = 72, **record_options):
        if widgets is None:
            raise ImportError("the explorer needs ipywidgets: pip install 'lambert-tutorial[notebooks]'")
        self.recording, self.agent, self.tokenizer, self.dpi = recording, agent, tokenizer, dpi
        self.record_options, self.drawn, self._paused = record_options, {}, False
        self.step = widgets.IntSlider(value=0, min=0, max=0, description="step", continuous_update=False)
        self.play = widgets.Play(value=0, min=0, max=0, interval=700, description="play")
        widgets.jslink((self.play, "value"), (self.step, "value"))  # in the browser, no kernel round trip
        self.layer = widgets.Dropdown(description="layer")
        self.head = widgets.ToggleButtons(style={"button_width": "80px"})
        self.overlay = widgets.Checkbox(False, description="maps over the agent's view")
        self.info, self.image = widgets.HTML(), widgets.Image(format="png")
        self._set_options(layer)
        for control in (self.step, self.layer, self.head, self.overlay):
            control.observe(lambda _: self.draw(), names="value")
        rows = [widgets.HBox([self.play, self.step, self.layer]), widgets.HBox([self.head, self.overlay])]
        self.widget = widgets.VBox(self._recorder() + rows + [self.info, self.image])
        self.draw()

    def _set_options(self, layer: int) -> None:
        """Slider range and the layer and head choices for the current recording (no redraw)."""
        n_steps, n_layers, n_heads = self.recording.attentions.shape[:3]
        with self._quiet():
            self.step.value = self.play.value = 0
            self.step.max = self.play.max = n_steps - 1
            self.layer.options = [(f"layer {i + 1}", i) for i in range(n_layers)]
            self.layer.value = min(layer, n_layers - 1)
            self.head.options = [("all heads", ALL_HEADS)] + [(f"head {h + 1}", h) for h in range(n_heads)]
            self.head.value = ALL_HEADS

    @contextmanager
    def _quiet(self):
        """Skip drawing while several controls change at once."""
        self._paused = True
        try:
            yield
        finally:
            self._paused = False

    def _recorder(self) -> list:
        """Controls to record a new episode; none without an agent."""
        if self.agent is None:
            return []
        tasks = list(dict.fromkeys([self.recording.env_id, GOTO_DOOR, FETCH, GOTO_OBJECT]))  # the shown one first
        self.env_id = widgets.Dropdown(options=tasks, value=tasks[0], description="task")
        self.mission = widgets.Text(self.recording.mission, description="mission", placeholder="any")
        self.seed = widgets.IntText(self.recording.seed, description="seed", layout={"width": "160px"})
        self.record = widgets.Button(description="record", button_style="primary")
        self.record.on_click(lambda _: self.record_new())
        return [widgets.HBox([self.env_id, self.mission, self.seed, self.record])]

    def record_new(self) -> None:
        """Record an episode of the chosen task and mission with the agent; a bad mission is reported, not raised."""
        try:
            recording = record_episode(self.agent, self.tokenizer, self.env_id.value, self.seed.value,
                                       self.mission.value.strip() or None, **self.record_options)
        except ValueError as error:
            self.info.value = f"<span style='color:#b00'>{escape(str(error))}</span>"
            return
        self.recording, self.seed.value = recording, recording.seed  # the seed that gave the mission
        self._set_options(self.layer.value)
        self.draw()

    def draw(self) -> None:
        """Draw the chosen step, layer and head(s) into the Image widget."""
        if self._paused:
            return
        rec, t, layer = self.recording, self.step.value, self.layer.value
        heads = list(range(rec.attentions.shape[2])) if self.head.value == ALL_HEADS else [self.head.value]
        att = split_cls_row(rec.attentions[t, layer, heads, 0], len(rec.words))  # [CLS] row: (heads, L)
        action = ACTION_NAMES[rec.actions[t]]
        view = rec.views[t] if self.overlay.value else None
        fig = explorer_view(rec.frames[t], rec.view_boxes[t], att, rec.words, heads, view, f"step {t}: {action}")
        self.image.value = figure_png(fig, self.dpi)
        self.info.value = (f"<b>{escape(rec.mission)}</b> &nbsp; {task_name(rec.env_id)}, seed {rec.seed} &nbsp; "
                           f"step {t + 1}/{len(rec)}: <code>{action}</code>, reward {rec.rewards[t]:.2f}")
        self.drawn = {"step": t, "layer": layer, "heads": heads, "type": att.type, "color": att.color,
                      "words": att.words}

    def _repr_mimebundle_(self, **kwargs):
        return self.widget._repr_mimebundle_(**kwargs)
