"""The attention explorer: agents side by side on one scene, step by step, replayed under an instruction the reader
types. The pictures are pure functions of a Recording; the widgets only pick what to show."""

from __future__ import annotations

import io
from contextlib import contextmanager
from html import escape
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.image import imread, imsave

try:
    import ipywidgets as widgets
except ImportError:  # recording works without widgets (e.g. for `figures`); only Explorer needs them
    widgets = None

from lambert_tutorial.figures.attention import Scales, explorer_view, split_cls_row
from lambert_tutorial.envs import ACTION_NAMES, FETCH, GOTO_DOOR, GOTO_OBJECT, task_name
from lambert_tutorial.figures.plots import NOT_TRAINED, figure_png
from lambert_tutorial.figures.recording import NamedAgent, Recording, load_named_agent, record_episode

ALL_HEADS = -1  # the head selector's value for "all heads"


def policy_figure(probs: np.ndarray, values: np.ndarray, step: int, action: int, title: str = "") -> Figure:
    """pi(a|o) at `step` as bars named by action (the one taken in orange), and V(o) along the episode.

    probs (T, n_actions), values (T,).
    """
    fig = Figure(figsize=(3.2, 2.9), layout="constrained")
    bars, value = fig.subplots(2, 1, height_ratios=(2, 1))
    colors = ["tab:orange" if a == action else "tab:gray" for a in range(len(ACTION_NAMES))]
    bars.barh(ACTION_NAMES, probs[step], color=colors)
    bars.invert_yaxis()  # MiniGrid's order, top down
    bars.set_xlim(0, 1)
    bars.tick_params(labelsize=8)
    bars.set_title(f"{title}\nπ(a|o) at step {step}" if title else f"π(a|o) at step {step}", fontsize=9)
    value.plot(np.arange(len(values)), values, color="tab:purple", marker=".")
    value.plot([step], [values[step]], marker="o", color="tab:orange", linestyle="none")
    value.set_title(f"V(o) = {values[step]:.3f}", fontsize=9)
    value.set_xlabel("step", fontsize=8)
    value.tick_params(labelsize=7)
    value.ticklabel_format(axis="y", useOffset=False)  # a near-constant V reads as itself, not as "1e-6 + 0.22"
    return fig


def stack_pngs(rows: Sequence[Sequence[bytes]]) -> bytes:
    """One PNG of several: the images of a row side by side, the rows one under the other, on white."""
    images = [[imread(io.BytesIO(png), format="png")[..., :3] for png in row] for row in rows]
    heights = [max(im.shape[0] for im in row) for row in images]
    width = max(sum(im.shape[1] for im in row) for row in images)
    canvas = np.ones((sum(heights), width, 3), dtype=np.float32)
    top = 0
    for row, height in zip(images, heights):
        left = 0
        for im in row:
            canvas[top:top + im.shape[0], left:left + im.shape[1]] = im
            left += im.shape[1]
        top += height
    out = io.BytesIO()
    imsave(out, canvas, format="png")
    return out.getvalue()


class Explorer:
    """Agents side by side on one scene: each one's pi(a|o), V(o) and [CLS] attention at the chosen step.

    Controls: a new scene (task, seed); an instruction to replay every agent under, from the same start state; step
    and play, layer, head, and the maps over the agent's view. The agents act with their sampled policy, as in
    training; `record_options` go to record_episode (e.g. max_steps, or greedy=True for the most likely action).
    `drawn` holds, per agent, the arrays of the pictures last drawn, for tests and for a reader's own plots;
    `snapshot()` is the view as one PNG.
    """

    def __init__(self, agents: Sequence[NamedAgent], env_id: str = GOTO_DOOR, seed: int = 0,
                 mission: str | None = None, layer: int = 1, dpi: int = 72, **record_options):
        if widgets is None:
            raise ImportError("the explorer needs ipywidgets: pip install 'lambert-tutorial[notebooks]'")
        if not agents:
            raise ValueError("the explorer needs at least one agent")
        self.agents, self.dpi, self.record_options = list(agents), dpi, record_options
        self.recordings = self._play(env_id, seed, mission=mission)
        self.drawn: list[dict] = []
        self._paused = False
        tasks = list(dict.fromkeys([env_id, GOTO_DOOR, FETCH, GOTO_OBJECT]))
        self.env_id = widgets.Dropdown(options=tasks, value=env_id, description="task")
        self.seed = widgets.IntText(self.recordings[0].seed, description="seed", layout={"width": "160px"})
        self.new_scene_button = widgets.Button(description="new scene")
        self.instruction = widgets.Text(self.recordings[0].mission, description="instruction",
                                        placeholder="e.g. go to the blue door", layout={"width": "380px"})
        self.replay_button = widgets.Button(description="replay", button_style="primary")
        self.message = widgets.HTML()
        self.new_scene_button.on_click(lambda _: self.new_scene())
        self.replay_button.on_click(lambda _: self.replay())
        self.step = widgets.IntSlider(value=0, min=0, max=0, description="step", continuous_update=False)
        self.play = widgets.Play(value=0, min=0, max=0, interval=900, description="play")
        widgets.jslink((self.play, "value"), (self.step, "value"))  # in the browser, no kernel round trip
        self.layer = widgets.Dropdown(description="layer")
        self.head = widgets.ToggleButtons(style={"button_width": "80px"})
        self.overlay = widgets.Checkbox(False, description="maps over the agent's view")
        fit = {"max_width": "100%", "height": "auto"}  # a picture wider than the page shrinks, never clipped
        self.panels = [(widgets.HTML(), widgets.Image(format="png", layout=fit), widgets.Image(format="png", layout=fit))
                       for _ in agents]
        for widget, name in [(self.instruction, "instruction"), (self.replay_button, "replay"),
                             (self.message, "message")] + [(w, n) for panel in self.panels
                                                           for w, n in zip(panel, ("header", "policy", "attention"))]:
            widget.add_class(f"explorer-{name}")  # names for a browser (and a stylesheet) to find them by
        self._set_options(layer)
        for control in (self.step, self.layer, self.head, self.overlay):
            control.observe(lambda _: self.draw(), names="value")
        self.widget = widgets.VBox(
            [widgets.HBox([self.env_id, self.seed, self.new_scene_button]),
             widgets.HBox([self.instruction, self.replay_button]), self.message,
             widgets.HBox([self.play, self.step, self.layer]), widgets.HBox([self.head, self.overlay])]
            + [widgets.VBox([header, policy, attention]) for header, policy, attention in self.panels])
        self.draw()

    def _play(self, env_id: str, seed: int, mission: str | None = None,
              instruction: str | None = None) -> list[Recording]:
        """One episode per agent from the same scene."""
        return [record_episode(a.agent, a.tokenizer, env_id, seed, mission, instruction,
                               **{"greedy": False, **self.record_options}) for a in self.agents]

    def _set_options(self, layer: int) -> None:
        """Slider range (the longest episode), layer and head choices for the current recordings; no redraw."""
        n_steps = max(len(rec) for rec in self.recordings)
        n_layers, n_heads = self.recordings[0].attentions.shape[1:3]
        with self._quiet():
            self.step.max = self.play.max = n_steps - 1
            self.step.value = self.play.value = min(self.step.value, n_steps - 1)  # a replay stays at its step
            self.layer.options = [(f"layer {i + 1}", i) for i in range(n_layers)]
            self.layer.value = min(layer, n_layers - 1)
            if len(self.head.options) != n_heads + 1:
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

    def _show(self, recordings: list[Recording], message: str) -> None:
        self.recordings = recordings
        self._set_options(self.layer.value)
        self.draw()
        self.message.value = message  # last: in a browser, the message says the pictures are all there

    def new_scene(self) -> None:
        """Every agent on the chosen task's scene at the chosen seed, under the scene's own mission."""
        recordings = self._play(self.env_id.value, self.seed.value)
        self.instruction.value = recordings[0].mission
        self._show(recordings, f"scene {recordings[0].seed} of {task_name(recordings[0].env_id)}: "
                               f"its own mission, <b>{escape(recordings[0].mission)}</b>")

    def replay(self) -> None:
        """Every agent from the same start state under the typed instruction; a bad word is reported, not played."""
        told, scene = " ".join(self.instruction.value.split()), self.recordings[0]
        try:
            for a in self.agents:
                a.tokenizer.word_ids(told)  # names an unknown word in one line
        except ValueError as error:
            self.message.value = f"<span style='color:#b00'>{escape(str(error))}; nothing replayed</span>"
            return
        recordings = self._play(scene.env_id, scene.seed, instruction=told)
        reward = ("the reward follows it" if recordings[0].rewarded else
                  "<b>unrewarded</b>: this scene holds no target for it, so every reward is 0")
        self._show(recordings, f"replayed scene {scene.seed} under <b>{escape(told)}</b> (its own mission: "
                               f"{escape(scene.scene_mission)}); {reward}")

    def draw(self) -> None:
        """Draw each agent's chosen step, layer and head(s) into its images."""
        if self._paused:
            return
        layer, n_heads = self.layer.value, self.recordings[0].attentions.shape[2]
        heads = list(range(n_heads)) if self.head.value == ALL_HEADS else [self.head.value]
        self.drawn = []
        steps = [min(self.step.value, len(rec) - 1) for rec in self.recordings]  # a shorter episode: its last step
        atts = [split_cls_row(rec.attentions[t, layer, heads, 0], len(rec.words))  # [CLS] row: (heads, L)
                for rec, t in zip(self.recordings, steps)]
        scales = Scales.of(atts)  # the models side by side on one scale per channel
        for agent, rec, t, att, (header, policy, attention) in zip(self.agents, self.recordings, steps, atts,
                                                                   self.panels):
            action = ACTION_NAMES[rec.actions[t]]
            view = rec.views[t] if self.overlay.value else None
            attention.value = figure_png(explorer_view(
                rec.frames[t], rec.view_boxes[t], att, rec.words, heads, view, f"{agent.label}\nstep {t}: {action}",
                None if agent.trained else NOT_TRAINED, scales), self.dpi)
            policy.value = figure_png(policy_figure(rec.probs, rec.values, t, rec.actions[t], agent.label), self.dpi)
            header.value = self._header(agent, rec, t, over=self.step.value > t)
            self.drawn.append({"label": agent.label, "step": t, "layer": layer, "heads": heads, "type": att.type,
                               "color": att.color, "words": att.words, "probs": rec.probs[t],
                               "value": float(rec.values[t]), "action": action, "scales": scales})

    @staticmethod
    def _header(agent: NamedAgent, rec: Recording, t: int, over: bool) -> str:
        """The agent, what it was told, this step, and its whole episode's actions and return."""
        ended = " (its episode is over)" if over else ""
        reward = f"{rec.rewards[t]:.2f}" if rec.rewarded else "0 (unrewarded)"
        actions = " ".join(ACTION_NAMES[a] for a in rec.actions)
        return (f"<b>{escape(agent.label)}</b> <small>{escape(agent.source)}</small><br>"
                f"<b>{escape(rec.mission)}</b> &nbsp; {task_name(rec.env_id)}, seed {rec.seed} &nbsp; "
                f"step {t + 1}/{len(rec)}{ended}: <code>{ACTION_NAMES[rec.actions[t]]}</code>, reward {reward}, "
                f"V(o) {rec.values[t]:.3f}<br>episode: <code class='episode-actions'>{actions}</code>, "
                f"return {rec.rewards.sum():.2f}")

    def snapshot(self) -> bytes:
        """The current view as one PNG: each agent's pi/V and attention images side by side, the agents stacked."""
        return stack_pngs([[policy.value, attention.value] for _, policy, attention in self.panels])

    def _repr_mimebundle_(self, **kwargs):
        return self.widget._repr_mimebundle_(**kwargs)


def explorer_of_runs(runs: str | Path, seed: int = 0, env_id: str = GOTO_DOOR, **options) -> Explorer:
    """The explorer of a sweep's multitask lamBERT and w/o ML of `seed` (untrained, and saying so, where a run has
    no weights), on scene `seed` of `env_id`: what `lambert-tutorial explore` serves."""
    from lambert_tutorial.runs.directory import RunDir

    agents = [load_named_agent(RunDir.of(Path(runs), "multitask", model, seed).path, model, seed=k)
              for k, model in enumerate(("lambert", "lambert-noml"))]
    return Explorer(agents, env_id, seed=seed, **options)
