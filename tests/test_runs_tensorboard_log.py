"""`train --tensorboard`: the scalars of log.csv in RUN/tensorboard/; without the package, one line saying what to do."""

import csv
import sys

import pytest

from lambert_tutorial.cli.parser import main

TRAIN = ["train", "--setting", "multitask", "--model", "cnn-gru", "--preset", "quick", "--tensorboard"]


def read_log(run) -> list[dict]:
    with open(run / "log.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_tensorboard_holds_every_number_of_log_csv_at_its_step_across_a_resume(tmp_path):
    pytest.importorskip("tensorboard", reason="the tensorboard extra is not installed: pip install -e '.[tensorboard]'")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    assert main(TRAIN + ["--out", str(tmp_path)]) == 0
    assert main(TRAIN + ["--out", str(tmp_path), "--steps", "192"]) == 0  # resumed: a second event file
    run = tmp_path / "multitask" / "cnn-gru" / "seed0"
    events = EventAccumulator(str(run / "tensorboard"), size_guidance={"scalars": 0}).Reload()
    rows = read_log(run)
    logged = {(column, int(row["step"])): float(value) for row in rows for column, value in row.items()
              if column != "step" and value != ""}
    board = {(tag, e.step): e.value for tag in events.Tags()["scalars"] for e in events.Scalars(tag)}
    assert {"return_std", "grad_norm", "loss_ppo", "return_mean/GoToDoor-5x5", "update"} <= {t for t, _ in board}
    assert board.keys() == logged.keys() and [int(r["step"]) for r in rows] == [64, 128, 192]
    assert all(board[k] == pytest.approx(v, rel=1e-6) for k, v in logged.items())  # stored as float32
    assert len(events.Scalars("grad_norm")) == 3  # once per update


def test_a_resume_hides_the_events_logged_after_its_checkpoint_as_log_csv_redoes_those_rows(tmp_path):
    pytest.importorskip("tensorboard", reason="the tensorboard extra is not installed: pip install -e '.[tensorboard]'")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from lambert_tutorial.runs.tensorboard_log import TensorBoardLog

    killed = TensorBoardLog(tmp_path)
    for update in (1, 2, 3):  # update 3 logged, then killed before its checkpoint
        killed.write({"update": update, "step": 64 * update, "loss_ppo": float(update)})
    killed.close()
    resumed = TensorBoardLog(tmp_path, resumed_at=128)  # from update 2's checkpoint
    resumed.write({"update": 3, "step": 192, "loss_ppo": 30.0})  # update 3 redone
    resumed.close()
    events = EventAccumulator(str(tmp_path / "tensorboard")).Reload()
    assert [(e.step, e.value) for e in events.Scalars("loss_ppo")] == [(64, 1.0), (128, 2.0), (192, 30.0)]


@pytest.mark.parametrize("command", [TRAIN, ["reproduce", "--preset", "quick", "--seeds", "0", "--tensorboard"]])
def test_tensorboard_without_the_package_is_refused_at_once_saying_how_to_install_it(command, tmp_path, capsys,
                                                                                      monkeypatch):
    monkeypatch.setitem(sys.modules, "tensorboard", None)  # as if it were not installed
    assert main(command + ["--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--tensorboard needs the tensorboard package: pip install -e '.[tensorboard]'" in err
    assert list(tmp_path.iterdir()) == []
