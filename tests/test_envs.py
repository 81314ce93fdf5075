import numpy as np
import pytest
from helpers import SCENE, door_position, stand_facing

from lambert_tutorial.envs import (
    FETCH,
    GOTO_DOOR,
    GOTO_OBJECT,
    MAX_MISSION_WORDS,
    MISSION_WORDS,
    VERB_PHRASES,
    EpisodeTracker,
    episode_seed,
    make_env,
    make_vector_env,
    scene_things,
    task_name,
    verb_phrase,
)


def test_multitask_vector_env_gives_equal_samples_of_each_task():
    envs = make_vector_env([FETCH, GOTO_DOOR], n_envs=6)
    obs = envs.reset(seed=3)
    seen = {FETCH: 0, GOTO_DOOR: 0}
    for _ in range(50):
        for i, mission in enumerate(obs["mission"]):
            env_id = envs.env_ids[envs.task_of[i]]
            # the sub-env really runs its task: GoToDoor missions name a door, Fetch missions never do
            assert mission.endswith("door") == (env_id == GOTO_DOOR)
            seen[env_id] += 1
        obs = envs.step(np.random.default_rng(0).integers(0, 7, 6)).obs
    envs.close()
    assert seen[FETCH] == seen[GOTO_DOOR] == 150


def test_vector_env_rejects_a_split_that_is_not_equal():
    with pytest.raises(ValueError, match="n_envs=5 must be a positive multiple of the number of tasks \\(2\\)"):
        make_vector_env([FETCH, GOTO_DOOR], n_envs=5)


def test_unknown_env_id_is_named():
    with pytest.raises(ValueError, match="'MiniGrid-Nope-v0'"):
        make_env("MiniGrid-Nope-v0")


@pytest.mark.parametrize("mission, phrase", [
    ("go to the red ball", "go to the"),
    ("go to the green door", "go to the"),
    ("get a blue key", "get a"),
    ("go get a purple ball", "go get a"),
    ("fetch a yellow key", "fetch a"),
    ("go fetch a grey ball", "go fetch a"),
    ("you must fetch a red key", "you must fetch a"),
])
def test_verb_phrase_of_every_mission_form(mission, phrase):
    assert verb_phrase(mission) == phrase


@pytest.mark.parametrize("mission", ["fetch the red key", "go to red ball", "you must fetch a red big key", ""])
def test_verb_phrase_rejects_other_forms(mission):
    with pytest.raises(ValueError, match="does not have the form"):
        verb_phrase(mission)


def test_real_missions_use_known_phrases_and_words(real_observations):
    _, missions = real_observations
    phrases = {verb_phrase(m) for m in missions}
    assert phrases == set(VERB_PHRASES)  # 12,000 observations meet every phrase of the three tasks
    words = {w for m in missions for w in m.split()}
    assert words <= set(MISSION_WORDS)
    assert max(len(m.split()) for m in missions) == MAX_MISSION_WORDS


def test_same_seed_same_first_observations_and_different_seed_differs():
    def first(seed):
        envs = make_vector_env([GOTO_OBJECT], n_envs=4)
        obs = envs.reset(seed=seed)
        envs.close()
        return obs

    a, b, c = first(7), first(7), first(8)
    np.testing.assert_array_equal(a["image"], b["image"])
    assert a["mission"] == b["mission"]
    assert not (np.array_equal(a["image"], c["image"]) and a["mission"] == c["mission"])


def test_sub_env_i_is_seeded_with_seed_plus_i():
    envs = make_vector_env([GOTO_OBJECT], n_envs=3)
    obs = envs.reset(seed=10)
    envs.close()
    single = make_env(GOTO_OBJECT)
    for i in range(3):
        alone, _ = single.reset(seed=10 + i)
        np.testing.assert_array_equal(obs["image"][i], alone["image"])


@pytest.mark.parametrize("asynchronous", [False, True])
def test_restored_envs_continue_exactly_like_uninterrupted_ones(asynchronous):
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 7, (120, 4))
    a = make_vector_env([FETCH, GOTO_DOOR], 4, asynchronous)
    a.reset(seed=5)
    for t in range(60):
        a.step(actions[t])
    state = a.state()
    assert sum(state["episodes"]) > 4  # episodes ended and were re-seeded along the way
    b = make_vector_env([FETCH, GOTO_DOOR], 4, asynchronous)
    b.restore(state)
    for t in range(60, 120):
        sa, sb = a.step(actions[t]), b.step(actions[t])
        np.testing.assert_array_equal(sa.obs["image"], sb.obs["image"])
        assert sa.obs["mission"] == sb.obs["mission"]
        np.testing.assert_array_equal(sa.rewards, sb.rewards)
        np.testing.assert_array_equal(sa.terminated, sb.terminated)
    a.close()
    b.close()


def test_final_obs_is_the_last_observation_of_the_finished_episode():
    envs = make_vector_env([GOTO_DOOR], 2)
    envs.reset(seed=0)
    done_action = np.array([6, 2])  # "done" ends the first env's episode at once; "forward" keeps the second going
    step = envs.step(done_action)
    assert step.terminated.tolist() == [True, False]
    single = make_env(GOTO_DOOR)
    single.reset(seed=0)
    last, *_ = single.step(6)
    np.testing.assert_array_equal(step.final_obs["image"][0], last["image"])
    first_of_next, _ = single.reset(seed=episode_seed(0, 0, 1))
    np.testing.assert_array_equal(step.obs["image"][0], first_of_next["image"])
    envs.close()


def test_a_time_limit_given_truncates_every_episode_there_and_none_keeps_each_tasks_own():
    envs = make_vector_env([FETCH, GOTO_DOOR], 4, max_steps=5)
    envs.reset(seed=0)
    left = np.array([0, 0, 0, 0])  # turning in place never reaches a target
    truncated = [envs.step(left).truncated.tolist() for _ in range(5)]
    assert truncated == [[False] * 4] * 4 + [[True] * 4] and envs.episodes == [1] * 4  # reset after step 5
    envs.close()
    assert make_env(FETCH, max_steps=5).unwrapped.max_steps == 5
    assert make_env(FETCH).unwrapped.max_steps == 125 and make_env(GOTO_DOOR).unwrapped.max_steps == 100  # MiniGrid's


def test_episode_tracker_reports_each_finished_episode_with_its_task():
    tracker = EpisodeTracker(n_envs=2)
    task_of = np.array([0, 1])
    assert tracker.update(np.array([0.0, 0.0]), np.array([False, False]), ["a", "b"], task_of) == []
    done = tracker.update(np.array([0.0, 0.7]), np.array([False, True]), ["a", "b"], task_of)
    assert done == [(1, 1, "b", 0.7, 2)]
    done = tracker.update(np.array([0.5, 0.0]), np.array([True, True]), ["a", "c"], task_of)
    assert done == [(0, 0, "a", 0.5, 3), (1, 1, "c", 0.0, 1)]


def test_task_name():
    assert task_name(GOTO_DOOR) == "GoToDoor-5x5"


def test_subprocess_envs_give_the_same_steps_as_in_process_ones():
    actions = np.random.default_rng(1).integers(0, 7, (80, 4))
    local = make_vector_env([FETCH, GOTO_DOOR], 4, asynchronous=False)
    remote = make_vector_env([FETCH, GOTO_DOOR], 4, asynchronous=True)
    first = local.reset(seed=2), remote.reset(seed=2)
    assert first[0]["mission"] == first[1]["mission"]
    finished = 0
    for t in range(80):
        a, b = local.step(actions[t]), remote.step(actions[t])
        for key in ("rewards", "terminated", "truncated"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
        for obs_a, obs_b in ((a.obs, b.obs), (a.final_obs, b.final_obs)):
            np.testing.assert_array_equal(obs_a["image"], obs_b["image"])
            assert obs_a["mission"] == obs_b["mission"]  # real missions, every word known
            assert all(verb_phrase(m) for m in obs_b["mission"])
        finished += int((a.terminated | a.truncated).sum())
    assert finished > 4  # resets were compared too
    local.close()
    remote.close()


@pytest.mark.parametrize("env_id", [GOTO_DOOR, FETCH, GOTO_OBJECT])
def test_a_counterfactual_mission_names_another_thing_of_the_same_scene_and_changes_nothing_else(env_id):
    true, false = make_vector_env([env_id], 8), make_vector_env([env_id], 8, counterfactual=True)
    obs_t, obs_f = true.reset(seed=4), false.reset(seed=4)
    rng = np.random.default_rng(0)
    changed = 0
    for _ in range(60):
        np.testing.assert_array_equal(obs_t["image"], obs_f["image"])  # the same scenes, step after step
        for i, (m_true, m_false) in enumerate(zip(obs_t["mission"], obs_f["mission"])):
            assert verb_phrase(m_false) == verb_phrase(m_true)
            color, kind = m_false.split()[-2:]
            env = false.envs.envs[i].unwrapped
            scene = env.grid.grid + [env.carrying]  # (an object picked up has left the grid)
            assert any(o is not None and (o.color, o.type) == (color, kind) for o in scene)  # present in the scene
            changed += m_false != m_true
        actions = rng.integers(0, 7, 8)
        step_t, step_f = true.step(actions), false.step(actions)
        np.testing.assert_array_equal(step_t.rewards, step_f.rewards)  # the reward follows the true target
        obs_t, obs_f = step_t.obs, step_f.obs
    true.close(), false.close()
    assert changed >= 0.85 * 60 * 8  # only scenes whose objects all look like the target keep their mission


def test_under_a_typed_door_the_reward_follows_it_in_gotodoor():
    env = make_env(GOTO_DOOR, counterfactual=True)
    obs, _ = env.reset(seed=SCENE, options={"mission": "go to the red door"})
    red = door_position(env, "red")
    assert obs["mission"] == env.unwrapped.mission == "go to the red door" and env.rewarded
    assert (env.unwrapped.target_pos, env.unwrapped.target_color) == (red, "red")  # the env's target is the typed door
    stand_facing(env, red)
    assert env.step(6)[1] > 0  # "done" beside the red door is paid ...
    env.reset(seed=SCENE, options={"mission": "go to the red door"})
    stand_facing(env, door_position(env, "blue"))
    assert env.step(6)[1] == 0  # ... beside the scene's own target, the blue door, it is not
    plain = make_env(GOTO_DOOR)
    plain.reset(seed=SCENE)
    stand_facing(plain, door_position(plain, "blue"))
    assert plain.step(6)[1] > 0  # (where the untold env pays)


def test_under_a_typed_object_the_reward_follows_it_in_fetch_and_gotoobject():
    env = make_env(FETCH, counterfactual=True)
    for seed in range(50):  # a scene with two different objects
        env.reset(seed=seed)
        (target, other), own = scene_things(env), env.unwrapped.mission
        if target[:2] != other[:2]:
            break
    if (target[0], target[1]) == tuple(own.split()[-2:]):
        target, other = other, target  # `target`: the object the scene does not ask for
    obs, _ = env.reset(seed=seed, options={"mission": f"fetch a {target[0]} {target[1]}"})
    assert env.rewarded and (env.unwrapped.targetColor, env.unwrapped.targetType) == target[:2]
    stand_facing(env, target[2])
    assert env.step(3)[1] > 0  # picking up the typed object is paid
    env.reset(seed=seed, options={"mission": f"fetch a {target[0]} {target[1]}"})
    stand_facing(env, other[2])
    assert env.step(3)[1] == 0
    goto = make_env(GOTO_OBJECT, counterfactual=True)
    goto.reset(seed=0)
    for color, kind, pos in scene_things(goto):
        goto.reset(seed=0, options={"mission": f"go to the {color} {kind}"})
        base = goto.unwrapped
        assert goto.rewarded and (base.target_pos, base.target_color, base.targetType) == (pos, color, kind)
