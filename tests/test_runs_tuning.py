"""The tuning protocol (tuning.py): one grid and one rule for every model, fixed before its runs."""

from lambert_tutorial.agents import MODEL_NAMES
from lambert_tutorial.runs.tuning import GRID, SEEDS, Point, select, tuning_jobs


def summary(last_return, collapsed=False):
    return {"last_return": last_return, "collapsed": collapsed}


def test_every_model_gets_the_same_grid_and_seeds_apart_from_the_sweeps():
    jobs = tuning_jobs()
    for model in MODEL_NAMES:
        assert sorted((p, j.seed) for p, j in jobs if j.model == model) == sorted(
            (p, s) for p in GRID for s in SEEDS)
    assert {p.lr for p in GRID} == {3e-4, 1e-3} and {p.minibatch_size for p in GRID} == {144, 576}
    assert not set(SEEDS) & {0, 1, 2} and {j.setting for _, j in jobs} == {"multitask"}
    assert [j.model for _, j in jobs[:8]] == ["cnn-gru"] * 8  # minutes each: first
    assert Point(3e-4, 144).overrides == ("ppo.lr=0.0003", "ppo.minibatch_size=144")


def test_the_rule_takes_the_best_mean_skips_collapsed_points_and_breaks_ties_to_the_lower_lr_then_larger_b():
    a, b, c, d = Point(3e-4, 144), Point(3e-4, 576), Point(1e-3, 144), Point(1e-3, 576)
    assert select({a: [summary(0.5), summary(0.6)], c: [summary(0.7), summary(0.8)]}) == c
    assert select({a: [summary(0.5), summary(0.6)], c: [summary(0.9, collapsed=True), summary(0.8)]}) == a
    assert select({a: [summary(0.1, True)] * 2, c: [summary(0.2, True)] * 2}) == c  # all collapsed: best of them
    assert select({a: [summary(0.795)] * 2, c: [summary(0.80)] * 2}) == a  # within 0.01: the lower lr
    assert select({a: [summary(0.80)] * 2, b: [summary(0.795)] * 2, d: [summary(0.5)] * 2}) == b  # then larger B


def fake_run(out, directory, model, seed, level, collapsed=False):
    """An evaluated multitask run of OUT/directory: 10 updates at return `level`, healthy unless `collapsed`."""
    import csv
    import json

    from lambert_tutorial.runs.directory import RunDir
    from lambert_tutorial.runs.tuning import SETTING

    columns = ["update", "step", "return_mean", "wall_s", "repr_spread", "pi_spread", "value_spread", "mission_tv",
               "max_sublayer_norm", "kl_floor", "approx_kl", "entropy"]
    run = RunDir.of(out / directory, SETTING, model, seed)
    run.path.mkdir(parents=True)
    spread = 0.0 if collapsed else 0.1
    with open(run.log_file, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        writer.writerows([u, u * 8064, level, 60.0 * u, 1.0, spread, spread, 0.2, "", 0.0, 0.01, 1.0]
                         for u in range(1, 11))
    run.per_mission_file.write_text(json.dumps({"per_task": {"GoToDoor-5x5": {"gap": 0.5}}}))


def test_the_report_lists_every_run_and_names_the_choice_once_every_point_has_both_seeds(tmp_path):
    from lambert_tutorial.runs.tuning import report

    def fake(point, seed, level, collapsed=False):
        fake_run(tmp_path, point.name, "cnn-gru", seed, level, collapsed)

    for i, point in enumerate(GRID):
        for seed in SEEDS:
            if point != GRID[-1] or seed == SEEDS[0]:  # the last point has one seed only
                fake(point, seed, 0.5 + 0.1 * i, collapsed=(i == 2))
    lines = report(tmp_path, ("cnn-gru",))  # no choice yet, so no table of the runs at the chosen point
    runs, points = lines[:lines.index("")], lines[lines.index("") + 1:]
    assert len(runs) == 2 + 2 * len(GRID) - 1 and not any("chosen" in line for line in lines)
    assert sum("| yes |" in line for line in runs) == 2  # the collapsed point's two seeds
    # the rule's reading, for the points whose two seeds have finished: their mean, and the collapse
    assert points[2:] == [f"| cnn-gru | {p.name} | 2 | {0.5 + 0.1 * i:.3f} | {'yes' if i == 2 else 'no'} |"
                          for i, p in enumerate(GRID[:-1])]
    fake(GRID[-1], SEEDS[1], 0.5 + 0.1 * 3)
    lines = report(tmp_path, ("cnn-gru",))
    chosen = lines[lines.index("") - 1]
    assert chosen.startswith(f"| **cnn-gru: chosen** | **{GRID[-1].lr:g}** | **{GRID[-1].minibatch_size}** |")


def test_at_each_chosen_point_the_time_limit_is_run_both_ways_and_transfer_with_the_critic_carried_and_reset():
    from lambert_tutorial.runs.tuning import FOLLOWUP_SEEDS, followup_tasks

    point = Point(1e-3, 144)
    multitask, transfer = followup_tasks({"cnn-gru": point, "lambert": Point(3e-4, 576)})
    cnn = [t for t in multitask if t.job.model == "cnn-gru"]
    assert [(t.directory, t.job.seed) for t in cnn] == [
        ("lr0.001_B144_bootstrap", 100), ("lr0.001_B144_bootstrap", 101), ("lr0.001_B144", 102),
        ("lr0.001_B144_bootstrap", 102)]  # seeds 100 and 101 of the terminal runs are the grid's own
    assert all(t.overrides[:2] == point.overrides and t.overrides[2:] == ("ppo.time_limit=bootstrap",)
               for t in cnn if t.directory.endswith("_bootstrap"))
    assert {(t.directory, t.job.seed) for t in transfer if t.job.model == "lambert"} == {
        ("lr0.0003_B576", 100), ("lr0.0003_B576_reset", 100)} and FOLLOWUP_SEEDS["bert"] == (100,)
    reset = [t for t in transfer if t.directory.endswith("_reset")]
    assert all(t.job.setting == "transfer" and t.overrides[-1] == "transfer_value_head=reset" for t in reset)


def test_where_w_o_ml_chooses_other_values_it_is_also_bootstrapped_at_the_first_sweeps_where_it_collapsed(tmp_path):
    from lambert_tutorial.runs.tuning import BOOTSTRAP, COLLAPSE_CHECK, FIRST_SWEEP, followup_tasks, report

    model, seed = COLLAPSE_CHECK
    assert (model, FIRST_SWEEP) == ("lambert-noml", Point(1e-3, 144)) and seed in SEEDS
    check = (FIRST_SWEEP.name + BOOTSTRAP, seed)
    multitask, transfer = followup_tasks({model: Point(3e-4, 144)})
    assert [(t.directory, t.job.seed) for t in multitask] == [("lr0.0003_B144_bootstrap", 100), check]
    assert multitask[-1].overrides == ("ppo.lr=0.001", "ppo.minibatch_size=144", "ppo.time_limit=bootstrap")
    assert all(t.directory.startswith("lr0.0003_B144") for t in transfer)  # no transfer from the check
    multitask, _ = followup_tasks({model: FIRST_SWEEP})  # chosen there: the follow-up is the check, once
    assert [(t.directory, t.job.seed) for t in multitask] == [check]
    assert followup_tasks({"lambert": Point(3e-4, 144)})[0][-1].job.model == "lambert"  # only w/o ML's

    for i, point in enumerate(GRID):  # w/o ML's grid, lr 3e-4 with B 144 the best; the check evaluated
        for s in SEEDS:
            fake_run(tmp_path, point.name, model, s, 0.9 if i == 0 else 0.5)
    fake_run(tmp_path, check[0], model, seed, 0.2, collapsed=True)
    lines = report(tmp_path, (model,))
    assert lines[-2:] == ["| lambert-noml | lr0.0003_B144 | 100 | 0.900 | — | — | — | — | — |",
                          "| lambert-noml | lr0.001_B144 | 100 | 0.500 | 0.200 | — | — | — | — |"]


def test_a_reset_transfer_finds_the_chosen_points_multitask_runs_through_a_relative_link(tmp_path):
    from lambert_tutorial.config import preset_config
    from lambert_tutorial.runs.files import save_checkpoint
    from lambert_tutorial.runs.train import transfer_source
    from lambert_tutorial.runs.tuning import followup_tasks, link_reset_sources

    point = Point(1e-3, 144)
    _, transfer = followup_tasks({"cnn-gru": point})
    finished = tmp_path / point.name / "multitask" / "cnn-gru" / "seed100"
    finished.mkdir(parents=True)
    save_checkpoint(finished / "checkpoint.pt", {"agent": {}, "complete": True, "step": 1})
    link_reset_sources(tmp_path, transfer)
    link_reset_sources(tmp_path, transfer)  # again: already there
    cfg = preset_config("small", "transfer", "cnn-gru", 100)
    reset_out = tmp_path / f"{point.name}_reset"
    assert transfer_source(cfg, reset_out).resolve() == (finished / "checkpoint.pt").resolve()
    assert not (reset_out / "multitask").resolve().is_relative_to(reset_out)  # a link, not a copy


def test_a_run_that_has_not_finished_an_episode_yet_has_no_return_and_still_shows(tmp_path):
    import csv
    import math

    from lambert_tutorial.runs.tuning import run_summary

    with open(tmp_path / "log.csv", "w", newline="") as f:
        csv.writer(f).writerows([["update", "step", "return_mean", "wall_s", "pi_spread", "value_spread"],
                                 [1, 8064, "", 90.0, 0.1, 0.1]])
    summary = run_summary(tmp_path)
    assert math.isnan(summary["last_return"]) and summary["updates"] == 1 and not summary["collapsed"]


def test_the_report_leaves_out_a_run_that_has_logged_nothing_yet(tmp_path):
    from lambert_tutorial.runs.sweep import Job
    from lambert_tutorial.runs.tuning import SETTING, report, run_dir_of

    run = run_dir_of(tmp_path, GRID[0], Job(SETTING, "lambert", SEEDS[0]))
    run.path.mkdir(parents=True)
    run.log_file.write_text("update,step,return_mean\n")  # the header of a run that just started
    assert report(tmp_path, ("lambert",)) == report(tmp_path / "nothing", ("lambert",))


def test_weights_are_kept_only_where_a_later_run_starts_from_them_and_an_evaluated_run_is_never_retrained(
        tmp_path, capsys):
    from lambert_tutorial.cli import main
    from lambert_tutorial.runs.files import save_checkpoint
    from lambert_tutorial.runs.sweep import Job, JobOptions
    from lambert_tutorial.runs.tuning import (SETTING, Task, drop_unused_weights, followup_tasks, link_reset_sources,
                                              run_of, run_tasks)

    chosen, other = Point(1e-3, 144), Point(3e-4, 144)
    multitask, transfer = followup_tasks({"cnn-gru": chosen})
    grid = [Task(p.name, Job(SETTING, m, s), p.overrides) for p in (chosen, other) for m in ("cnn-gru", "lambert")
            for s in SEEDS]
    tasks = grid + multitask

    def finish(task):  # finished and evaluated
        run = run_of(tmp_path, task)
        save_checkpoint(run.weights, {"agent": {}, "update": 1, "step": 1, "complete": True, "wall_s": 1.0})
        run.per_mission_file.write_text("{}")
        run.log_file.write_text("update,step,return_mean,wall_s\n1,8064,0.5,60\n")

    for task in tasks:
        finish(task)
    link_reset_sources(tmp_path, transfer)
    drop_unused_weights(tmp_path, tasks, {"cnn-gru": chosen})  # lamBERT's grid is not finished: no choice yet
    kept = {(t.directory, t.job.setting, t.job.model, t.job.seed) for t in tasks
            if run_of(tmp_path, t).weights.exists()}
    assert kept == {(chosen.name, SETTING, "cnn-gru", 100), (chosen.name, SETTING, "cnn-gru", 101),
                    (chosen.name, SETTING, "cnn-gru", 102),  # the transfer follow-ups start from these three
                    (chosen.name, SETTING, "lambert", 100), (other.name, SETTING, "lambert", 100)}  # until chosen
    assert (tmp_path / f"{chosen.name}_reset" / SETTING / "cnn-gru" / "seed100" / "weights.pt").exists()  # the link
    drop_unused_weights(tmp_path, tasks, {"cnn-gru": chosen, "lambert": other})
    lambert_at = {(t.directory, t.job.seed): run_of(tmp_path, t) for t in grid if t.job.model == "lambert"}
    assert lambert_at[(other.name, 100)].weights.exists()  # chosen now: its transfer follow-up starts here
    assert not lambert_at[(chosen.name, 100)].weights.exists()  # the point lamBERT did not choose
    for task in transfer[:-1]:  # CNN+GRU's transfer follow-ups, but for one
        finish(task)
    drop_unused_weights(tmp_path, tasks, {"cnn-gru": chosen, "lambert": other})
    cnn = [run_of(tmp_path, Task(chosen.name, Job(SETTING, "cnn-gru", seed), ())).weights for seed in (100, 101, 102)]
    assert [w.exists() for w in cnn] == [False, False, True]  # seed 102's reset transfer has not run yet
    dropped = lambert_at[(other.name, 101)]  # evaluated, its weights dropped
    args = ["train", "--setting", "multitask", "--model", "lambert", "--seed", "101", "--preset", "small",
            "--out", str(dropped.path.parents[2])] + [a for o in other.overrides for a in ("--set", o)]
    capsys.readouterr()
    assert main(args) == 2 and "is a finished, evaluated run that keeps no weights" in capsys.readouterr().err
    assert run_tasks(tmp_path, grid, 1, False, "again", JobOptions()) == [run_of(tmp_path, t).path for t in grid]
    assert all(run_of(tmp_path, t).log_rows() == [{"update": "1", "step": "8064", "return_mean": "0.5", "wall_s": "60"}]
               for t in grid)  # skipped, not trained anew
