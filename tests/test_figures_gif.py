"""`lambert-tutorial visualize`: a GIF of a run's agent playing, one frame per step and one per episode's end."""

import gymnasium as gym
import numpy as np
import pytest
from matplotlib.animation import PillowWriter
from PIL import Image

from lambert_tutorial import load_agent
from lambert_tutorial.cli.parser import main
from lambert_tutorial.config import quick
from lambert_tutorial.envs import GOTO_DOOR
from lambert_tutorial.figures.gif import END_HOLD_S, cls_attention
from lambert_tutorial.runs.train import train

MAX_STEPS, FPS = 3, 2  # short episodes keep every test at a few seconds


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A quick run (2 updates) of cnn-gru and of lambert."""
    out = tmp_path_factory.mktemp("runs")
    return {model: train(quick("scratch", model), out, progress=False) for model in ("cnn-gru", "lambert")}


def visualize(run, gif, *options: str) -> int:
    return main(["visualize", "--run", str(run), "--gif", str(gif), "--episodes", "2", "--max-steps", str(MAX_STEPS),
                 "--fps", str(FPS), *options])


def frame_durations(gif) -> list[int]:
    with Image.open(gif) as image:
        durations = []
        for k in range(image.n_frames):
            image.seek(k)
            durations.append(image.info["duration"])
        return durations


def episode_lengths(run, env_id: str, episodes: int = 2) -> list[int]:
    """The steps of each episode the GIF should show: the agent's most likely actions, seeds 0, 1, .."""
    agent, env, lengths = load_agent(run), gym.make(env_id), []
    for seed in range(episodes):
        obs, _ = env.reset(seed=seed)
        for step in range(1, MAX_STEPS + 1):
            obs, _, terminated, truncated, _ = env.step(agent.act(obs, deterministic=True))
            if terminated or truncated:
                break
        lengths.append(step)
    return lengths


@pytest.mark.parametrize("model", ["cnn-gru", "lambert"])
def test_the_gif_has_a_frame_per_step_and_a_held_one_for_each_episodes_end(runs, model, tmp_path, capsys):
    gif = tmp_path / "out" / "play.gif"  # the directory is made
    assert visualize(runs[model], gif) == 0
    assert f"wrote {gif}" in capsys.readouterr().out
    lengths = episode_lengths(runs[model], quick("scratch", model).env_ids[0])  # the default env: the run's task
    ends = np.cumsum([n + 1 for n in lengths]) - 1  # each episode: its steps, then its end
    step_ms, end_ms = 1000 // FPS, round(END_HOLD_S * FPS) * (1000 // FPS)
    assert frame_durations(gif) == [end_ms if k in ends else step_ms for k in range(ends[-1] + 1)]
    assert [p.name for p in gif.parent.iterdir()] == ["play.gif"]


def test_attention_sets_the_maps_beside_each_picture_for_lambert(runs, tmp_path):
    assert visualize(runs["lambert"], tmp_path / "plain.gif", "--env", GOTO_DOOR) == 0
    assert visualize(runs["lambert"], tmp_path / "attention.gif", "--env", GOTO_DOOR, "--attention") == 0
    with Image.open(tmp_path / "plain.gif") as plain, Image.open(tmp_path / "attention.gif") as attention:
        assert attention.n_frames == plain.n_frames  # the same episodes
        assert attention.size[0] > 2 * plain.size[0]  # frame, type map, color map


def test_the_attention_is_the_layer_2_cls_row_split_into_the_two_7x7_maps(runs):
    agent = load_agent(runs["lambert"])
    obs, _ = gym.make(GOTO_DOOR).reset(seed=0)
    att = cls_attention(agent, obs)
    assert att.type.shape == att.color.shape == (1, 7, 7) and att.words.shape == (1, len(obs["mission"].split()))
    out = agent.model(agent.tokens(obs), need_weights=True)
    row = out.attentions[1][0, :, 0].mean(0).detach().numpy()  # layer 2, [CLS] row, mean of the heads: (L,)
    np.testing.assert_allclose(att.type[0, 6, 3], row[1 + 6 * 7 + 3], rtol=1e-6)  # the agent's own cell
    np.testing.assert_allclose(att.color[0].sum(), row[50:99].sum(), rtol=1e-5)


def test_attention_is_refused_for_cnn_gru_in_one_line_with_nothing_written(runs, tmp_path, capsys):
    assert visualize(runs["cnn-gru"], tmp_path / "play.gif", "--attention") == 2
    err = capsys.readouterr().err
    assert "needs a lamBERT model" in err and "cnn-gru" in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("where, says", [("a_file/play.gif", "is a file, not a directory"),
                                         ("play.png", "is not a .gif file name")])
def test_a_bad_output_path_is_a_one_line_error_naming_it(runs, tmp_path, capsys, where, says):
    (tmp_path / "a_file").write_text("")
    with pytest.raises(SystemExit) as exit_:
        visualize(runs["cnn-gru"], tmp_path / where)
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and says in err and str(tmp_path / where) in err and err.count("\n") == 1


def test_a_failed_write_leaves_the_old_gif_and_no_partial_file(runs, tmp_path, monkeypatch, capsys):
    gif = tmp_path / "play.gif"
    gif.write_bytes(b"the old animation")

    def disk_full(writer):
        raise OSError("No space left on device")

    monkeypatch.setattr(PillowWriter, "finish", disk_full)
    assert visualize(runs["cnn-gru"], gif) == 2
    assert "No space left on device" in capsys.readouterr().err
    assert gif.read_bytes() == b"the old animation" and list(tmp_path.iterdir()) == [gif]
