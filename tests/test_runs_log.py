"""runs/log.py: the append-only log.csv that survives kills, resumes and new columns."""

import pytest

from lambert_tutorial.runs.log import RunLog

COLUMNS = ["update", "reward", "note"]


def test_append_rows_round_trip_with_header(tmp_path):
    log = RunLog(tmp_path / "log.csv", COLUMNS)
    log.append({"update": 1, "reward": 0.5, "note": "a"})
    log.append({"update": 2, "reward": 0.25})
    assert (tmp_path / "log.csv").read_text().splitlines()[0] == "update,reward,note"
    # Reopening the same file continues it instead of rewriting the header.
    again = RunLog(tmp_path / "log.csv", COLUMNS)
    assert again.rows() == [
        {"update": "1", "reward": "0.5", "note": "a"},
        {"update": "2", "reward": "0.25", "note": ""},
    ]


def test_unknown_column_rejected_by_name(tmp_path):
    log = RunLog(tmp_path / "log.csv", COLUMNS)
    with pytest.raises(ValueError, match="bogus"):
        log.append({"update": 1, "bogus": 3})
    assert log.rows() == []


def test_update_column_required(tmp_path):
    with pytest.raises(ValueError, match="update"):
        RunLog(tmp_path / "log.csv", ["reward"])


def test_truncate_keeps_rows_up_to_update_and_drops_torn_line(tmp_path):
    path = tmp_path / "log.csv"
    log = RunLog(path, COLUMNS)
    for u in range(1, 6):
        log.append({"update": u, "reward": u / 10})
    with open(path, "a") as f:
        f.write("6,0.")  # a row torn by a kill: no trailing newline
    assert [r["update"] for r in log.rows()] == ["1", "2", "3", "4", "5"]
    log.truncate(3)
    assert [r["update"] for r in log.rows()] == ["1", "2", "3"]
    assert path.read_text().endswith("\n")
    log.append({"update": 4, "reward": 9})
    assert [r["update"] for r in log.rows()] == ["1", "2", "3", "4"]
    assert not [p for p in tmp_path.iterdir() if p.name != "log.csv"]


def test_truncate_drops_torn_line_even_when_all_rows_kept(tmp_path):
    path = tmp_path / "log.csv"
    log = RunLog(path, COLUMNS)
    log.append({"update": 1})
    with open(path, "a") as f:
        f.write("2,0.3")
    log.truncate(100)
    assert path.read_text() == "update,reward,note\n1,,\n"


def test_mismatched_header_refused_naming_both(tmp_path):
    path = tmp_path / "log.csv"
    RunLog(path, COLUMNS)
    with pytest.raises(ValueError) as err:
        RunLog(path, ["update", "loss"])
    assert "note" in str(err.value) and "loss" in str(err.value)


def test_a_log_written_before_a_column_was_added_gains_it_keeping_its_rows(tmp_path):
    path = tmp_path / "log.csv"
    old = RunLog(path, ["update", "loss"])
    old.append({"update": 1, "loss": 0.5})
    new = RunLog(path, ["update", "loss", "grad_norm"])  # a newer version resumes the run
    new.append({"update": 2, "loss": 0.4, "grad_norm": 1.5})
    assert new.rows() == [{"update": "1", "loss": "0.5", "grad_norm": ""},
                          {"update": "2", "loss": "0.4", "grad_norm": "1.5"}]
