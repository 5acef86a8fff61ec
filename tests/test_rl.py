"""RL training from the shipped configs: tiny runs, resume, config errors."""

from __future__ import annotations

import json
import re
import shutil
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import load_analysis_script
from stable_baselines3.common.vec_env import unwrap_vec_normalize
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from src.kitchen.state import OBS_DIM
from src.rl.config import PAPER_TASKS, parse_config
from src.rl.evaluations import EVALUATION_COLUMNS, EVALUATIONS_CSV, read_evaluations
from src.rl.factories import build_model, make_env, silent_logger
from src.rl.runs.checkpoints import save_normalization
from src.rl.train import main
from src.utils.frames import frames_to_unit_range

CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "rl"
VARIANTS = (
    "ppo_state",
    "ppo_image",
    "ppo_dreamer",
    "ppo_dreamer_input",
    "ppo_dreamer_reward",
    "ppo_dreamer_sparse",
    "ppo_dreamer_cnn",
    "sac_state",
    "sac_her_dreamer",
)
# A few dozen env steps: two evaluations, a checkpoint, a GIF.
TINY = [
    # One env in this process: the shipped configs' subprocess workers are exercised by
    # test_state_variant_trains_in_subprocess_envs and the bench train layout test.
    "--env.n_envs", "1",
    "--env.vec_env", "dummy",
    "--total_timesteps", "32",
    "--env.max_episode_steps", "8",
    "--eval.freq", "16",
    "--eval.episodes", "1",
    "--eval.gif_freq", "32",
    "--checkpoint_freq", "16",
    "--progress_bar", "false",
]  # fmt: skip
# SAC's configs run torch on 2 threads, which pays at their batch of 256. At a test's
# tiny batch, with another job on the cores, the two threads wait on each other at every
# op: test_exact_resume's sac_state case took 237 s so beside a training run at nice 19,
# and 10 s on one thread. What the tests check does not depend on the thread count.
TINY_SAC_THREADS = ["--torch_threads", "1"]
TINY_ALGO = {
    "ppo": ["--ppo.n_steps", "16", "--ppo.batch_size", "16", "--ppo.n_epochs", "1"],
    "sac": [
        "--sac.learning_starts", "8", "--sac.buffer_size", "200", "--sac.batch_size", "8",
        *TINY_SAC_THREADS,
    ],
}  # fmt: skip


def _overrides(variant: str, tiny_models: dict[int, Path]) -> list[str]:
    algo = "sac" if variant.startswith("sac") else "ppo"
    args = ["--config", str(CONFIGS / f"{variant}.yaml"), *TINY, *TINY_ALGO[algo]]
    if "dreamer" in variant:
        # SB3's NatureCNN needs frames of at least 36 px: the CNN variant runs at 64.
        size = 64 if variant == "ppo_dreamer_cnn" else 32
        args += [
            "--env.kwargs.checkpoint",
            str(tiny_models[size]),
            "--env.kwargs.sampler_steps",
            "1",
        ]
    elif variant == "ppo_image":
        args += ["--env.kwargs.image_size", "32"]
    return args


def _events(run_dir: Path) -> EventAccumulator:
    accumulator = EventAccumulator(str(run_dir), size_guidance={"scalars": 0, "images": 0})
    accumulator.Reload()
    return accumulator


def _plugin_tags(run_dir, plugin: str) -> set[str]:
    """Tags of ``plugin``'s summaries in a run's event files (EventAccumulator does not
    list the hparams plugin's)."""
    from tensorboard.backend.event_processing.event_file_loader import EventFileLoader

    return {
        value.tag
        for path in run_dir.glob("events.out.tfevents.*")
        for event in EventFileLoader(str(path)).Load()
        for value in event.summary.value
        if value.metadata.plugin_data.plugin_name == plugin
    }


@pytest.mark.parametrize("variant", VARIANTS)
def test_shipped_config_trains_and_logs_eval_metrics(variant, tiny_models, tmp_path):
    run_dir = tmp_path / variant / "seed0"
    assert main([*_overrides(variant, tiny_models), "--output_dir", str(run_dir)]) == 0

    events = _events(run_dir)
    scalars = events.Tags()["scalars"]
    for tag in ("eval/success_rate", "eval/sparse_return", "eval/episode_length", "time/elapsed_s"):
        assert tag in scalars, tag
    assert [event.step for event in events.Scalars("eval/success_rate")] == [16, 32]
    # Task by task (here kettle alone): the tasks done per episode, summed over tasks.
    per_task = events.Scalars("eval/task_completion/kettle")
    assert [event.value for event in per_task] == [
        event.value for event in events.Scalars("eval/sparse_return")
    ]
    assert "hyperparameters/text_summary" in events.Tags()["tensors"]
    assert "_hparams_/experiment" in _plugin_tags(run_dir, "hparams")  # the HParams view
    if variant in ("ppo_state", "sac_state"):
        assert "eval/frames" not in events.Tags()["images"]
    else:  # current | imagined | reached, side by side
        image = events.Images("eval/frames")[-1]
        assert image.width == 3 * image.height
    assert json.loads((run_dir / "checkpoints" / "latest.json").read_text())["step"] == 32
    assert (run_dir / "gifs" / "step_000000032.gif").is_file()
    rows = read_evaluations(run_dir / EVALUATIONS_CSV)
    assert [row["step"] for row in rows] == [16, 32]
    assert set(rows[0]) == set(EVALUATION_COLUMNS)
    assert parse_config(["--config", str(run_dir / "config.yaml")])[0].variant == variant


def test_evaluations_and_gifs_at_a_step_play_the_checkpoint_of_that_step(
    tiny_models, tmp_path, monkeypatch
):
    """Evaluated and filmed after the update that used the steps so far, as checkpoints
    are taken: the weights each evaluation scored and each GIF played are those of the
    checkpoint at its step, and the last ones the final policy's."""
    from src.rl import callbacks
    from src.rl.runs.checkpoints import load_model_checkpoint

    played: dict[str, dict[int, list[np.ndarray]]] = {"evaluation": {}, "gif": {}}

    def recording(kind, method):
        def record_then_call(self):
            weights = [p.detach().clone().numpy() for p in self.model.policy.parameters()]
            played[kind][self.num_timesteps] = weights
            return method(self)

        return record_then_call

    monkeypatch.setattr(
        callbacks.SuccessEvalCallback,
        "evaluate",
        recording("evaluation", callbacks.SuccessEvalCallback.evaluate),
    )
    monkeypatch.setattr(
        callbacks.RolloutGifCallback,
        "_on_due",
        recording("gif", callbacks.RolloutGifCallback._on_due),
    )
    run_dir = tmp_path / "ppo_state" / "seed0"
    assert main([*_overrides("ppo_state", tiny_models), "--output_dir", str(run_dir)]) == 0
    assert sorted(played["evaluation"]) == [16, 32]
    assert sorted(played["gif"]) == [32]  # eval.gif_freq 32: the last step, after training
    config, _ = parse_config(["--config", str(run_dir / "config.yaml")])
    venv = make_env(config, 1, seed=0, evaluation=True)
    model = build_model(config, venv)
    for by_step in played.values():
        for step, weights in by_step.items():
            load_model_checkpoint(model, run_dir / "checkpoints" / f"model_{step:09d}.zip")
            saved = [p.detach().numpy() for p in model.policy.parameters()]
            for played_tensor, saved_tensor in zip(weights, saved, strict=True):
                np.testing.assert_array_equal(played_tensor, saved_tensor)
    venv.close()


def test_resume_continues_the_step_count(tiny_models, tmp_path, monkeypatch):
    from src.rl.records import commits

    # The first start records this checkout's commit; the resume stands for other code
    # (a fixed commit, so the record must tell the two apart, and the test holds in a
    # checkout whose HEAD moves meanwhile).
    run_dir = tmp_path / "run"
    args = [*_overrides("ppo_state", tiny_models), "--output_dir", str(run_dir)]
    assert main(args) == 0
    monkeypatch.setattr(commits, "git_commit", lambda: "b" * 40)
    # A second run into the same directory must not silently start over.
    assert main([*args, "--total_timesteps", "64"]) == 2
    assert main([*args, "--total_timesteps", "64", "--resume", "true"]) == 0

    steps = [event.step for event in _events(run_dir).Scalars("eval/success_rate")]
    assert steps == [16, 32, 48, 64]
    assert [row["step"] for row in read_evaluations(run_dir / EVALUATIONS_CSV)] == steps
    checkpoint = json.loads((run_dir / "checkpoints" / "latest.json").read_text())
    assert checkpoint["step"] == 64
    # The latest checkpoint and the one before it, the way back if the latest is damaged.
    assert sorted(p.name for p in (run_dir / "checkpoints").iterdir()) == [
        "latest.json",
        "model_000000048.zip",
        "model_000000064.zip",
        "normalization_000000048.npz",
        "normalization_000000064.npz",
        "previous.json",
        "run_state_000000048.npz",
        "run_state_000000064.npz",
    ]
    # The code of each start, from the step it started at; the refused start left none.
    starts = [
        line.split(" ", 1) for line in (run_dir / commits.RUN_COMMITS).read_text().splitlines()
    ]
    first, second = starts[0][1], "b" * 40
    assert re.fullmatch(r"[0-9a-f]{40}( \(with uncommitted changes\))?", first), first
    assert starts == [["0", first], ["32", second]]
    assert commits.read_run_commits(run_dir) == [first, second]
    assert commits.describe_run_starts(commits.read_run_starts(run_dir)) == (
        f"{first} then {second} from step 32"
    )


def test_resume_keeps_the_window_of_last_episodes(tiny_models, tmp_path):
    # rollout/ep_rew_mean, ep_len_mean and success_rate average SB3's last 100 episodes:
    # a resumed run averages over the episodes before the resume too, as an uninterrupted
    # run does, not over the few since.
    run_dir = tmp_path / "run"
    args = [*_overrides("ppo_state", tiny_models), "--output_dir", str(run_dir)]
    assert main(args) == 0
    pointer = run_dir / "checkpoints" / "latest.json"
    before = json.loads(pointer.read_text())["episodes"]
    assert [info["l"] for info in before["infos"]] == [8, 8, 8, 8]  # 32 steps of 8-step episodes
    assert len(before["successes"]) == 4
    assert main([*args, "--total_timesteps", "64", "--resume", "true"]) == 0
    after = json.loads(pointer.read_text())["episodes"]
    assert after["infos"][:4] == before["infos"] and len(after["infos"]) == 8
    assert after["successes"][:4] == before["successes"] and len(after["successes"]) == 8


def test_checkpoint_holds_the_update_of_the_rollout_it_ends(tiny_models, tmp_path):
    # 16-step rollouts, a checkpoint every 16 steps: the one at 16 must come after the
    # first update, or a run resumed from it never learns from those 16 steps.
    run_dir = tmp_path / "run"
    assert main([*_overrides("ppo_state", tiny_models), "--output_dir", str(run_dir)]) == 0
    directory = run_dir / "checkpoints"
    updates = {}
    for pointer in ("previous.json", "latest.json"):
        entry = json.loads((directory / pointer).read_text())
        with zipfile.ZipFile(directory / entry["model"]) as archive:
            updates[entry["step"]] = json.loads(archive.read("data"))["_n_updates"]
    assert updates == {16: 1, 32: 2}  # one epoch per rollout


def _replay_checkpoint(run_dir: Path) -> dict:
    from src.rl.runs.checkpoints import load_latest_checkpoint

    return load_latest_checkpoint(run_dir)


def test_sac_resumes_with_its_replay_buffer(tiny_models, tmp_path, capsys):
    """A resumed SAC run keeps learning from the transitions it stored before, instead
    of refilling an empty buffer: the checkpoint holds them as plain arrays."""
    from src.rl.runs.resume import resume_model

    run_dir = tmp_path / "run"
    args = [*_overrides("sac_state", tiny_models), "--output_dir", str(run_dir)]
    assert main(args) == 0
    checkpoint = _replay_checkpoint(run_dir)
    assert checkpoint["replay_buffer"].name == "replay_buffer_000000032.npz"
    with np.load(checkpoint["replay_buffer"], allow_pickle=False) as saved:
        assert saved["actions"].shape[0] == 32 and int(saved["pos"]) == 32

    config, _ = parse_config([*args, "--resume", "true"])
    venv = make_env(config, 1, seed=0, evaluation=False)
    model = resume_model(config, venv, checkpoint)
    buffer = model.replay_buffer
    assert buffer.pos == 32 and not buffer.full
    assert model.learning_starts == config.sac.learning_starts  # no refill
    with np.load(checkpoint["replay_buffer"], allow_pickle=False) as saved:
        np.testing.assert_array_equal(buffer.observations[:32], saved["observations"])
        np.testing.assert_array_equal(buffer.rewards[:32], saved["rewards"])
    assert not buffer.observations[32:].any()
    venv.close()

    # Resumed through the command, it trains on from step 32 without a refill.
    assert main([*args, "--total_timesteps", "64", "--resume", "true"]) == 0
    out = capsys.readouterr().out
    assert "refilling" not in out
    assert _replay_checkpoint(run_dir)["step"] == 64
    names = sorted(path.name for path in (run_dir / "checkpoints").glob("replay_buffer_*"))
    assert names == ["replay_buffer_000000048.npz", "replay_buffer_000000064.npz"]


@pytest.mark.parametrize("reward_type", ["pixel", "pixel+sparse"])
def test_her_replay_buffer_round_trips_its_episodes_and_infos(tiny_models, tmp_path, reward_type):
    from src.rl.runs.replay_buffer import load_replay_buffer, save_replay_buffer

    args = [*_overrides("sac_her_dreamer", tiny_models), "--env.kwargs.reward_type", reward_type]
    config, _ = parse_config(args)
    venv = make_env(config, 1, seed=0, evaluation=False)
    model = build_model(config, venv)
    model.set_logger(silent_logger())  # no SB3-* folder in /tmp
    model.learn(20)  # 2 whole 8-step episodes, and 4 steps of a third
    saved = model.replay_buffer
    path = tmp_path / "buffer.npz"
    save_replay_buffer(saved, path)

    restored = build_model(config, venv).replay_buffer
    load_replay_buffer(restored, path)
    assert restored.pos == 20
    for key in saved.observations:
        np.testing.assert_array_equal(restored.observations[key][:20], saved.observations[key][:20])
        np.testing.assert_array_equal(
            restored.next_observations[key][:20], saved.next_observations[key][:20]
        )
    np.testing.assert_array_equal(restored.ep_start[:20], saved.ep_start[:20])
    # The two whole episodes as they were; the one in progress still open (no length
    # yet, so HER does not sample it), for the resumed env's episode to go on filling.
    np.testing.assert_array_equal(restored.ep_length[:16, 0], [8] * 16)
    np.testing.assert_array_equal(restored.ep_length[16:20, 0], [0] * 4)
    assert not restored.dones[19, 0] and not restored.timeouts[19, 0]
    assert restored._current_ep_start[0] == 16
    if saved.copy_info_dict:  # pixel+sparse: relabelled rewards read the sparse term
        for row in range(20):
            assert restored.infos[row, 0]["sparse_reward"] == saved.infos[row, 0]["sparse_reward"]
    restored.sample(8)  # samples and relabels from the restored episodes
    venv.close()


def test_a_replay_buffer_of_another_config_or_damaged_is_refused(tiny_models, tmp_path, capsys):
    run_dir = tmp_path / "run"
    args = [*_overrides("sac_state", tiny_models), "--output_dir", str(run_dir)]
    assert main(args) == 0
    resume = [*args, "--total_timesteps", "64", "--resume", "true"]
    buffer_path = _replay_checkpoint(run_dir)["replay_buffer"]
    original = buffer_path.read_bytes()

    with np.load(buffer_path, allow_pickle=False) as saved:
        arrays = {name: saved[name] for name in saved.files}
    arrays["observations"] = arrays["observations"][..., :10]
    with open(buffer_path, "wb") as file:
        np.savez(file, **arrays)
    assert main(resume) == 2
    assert "observations is float64 (1, 10) per transition" in capsys.readouterr().err

    buffer_path.write_bytes(original[: len(original) // 2])
    assert main(resume) == 2
    err = capsys.readouterr().err
    assert "replay_buffer_000000032.npz is damaged" in err and "previous checkpoint" in err
    assert "Traceback" not in err


def test_sac_checkpoint_without_a_replay_buffer_is_not_resumed(tiny_models, tmp_path, capsys):
    """A checkpoint of the version before the buffer was kept would go on learning from
    an empty buffer, which the run never did: not called a resume, refused."""
    run_dir = tmp_path / "run"
    args = [*_overrides("sac_state", tiny_models), "--output_dir", str(run_dir)]
    assert main(args) == 0
    pointer = run_dir / "checkpoints" / "latest.json"
    entry = json.loads(pointer.read_text())
    (run_dir / "checkpoints" / entry.pop("replay_buffer")).unlink()
    pointer.write_text(json.dumps(entry))
    capsys.readouterr()
    assert main([*args, "--total_timesteps", "48", "--resume", "true"]) == 2
    err = capsys.readouterr().err
    assert "did not save the replay buffer" in err and "start a new run" in err
    assert "Traceback" not in err


def test_run_commits_leave_out_starts_that_a_later_start_replaced(tmp_path):
    from src.rl.records.commits import (
        RUN_COMMITS,
        describe_run_starts,
        read_run_commits,
        read_run_starts,
    )

    # b, c and e trained from 20k and 30k, but d resumed at 10k (from an older
    # checkpoint) and redid their steps; what is kept is a's 0–10k, d's, then a's again.
    starts = ["0 a", "20000 b", "20000 c", "30000 e", "10000 d", "40000 a"]
    (tmp_path / RUN_COMMITS).write_text("\n".join(starts) + "\n")
    assert read_run_commits(tmp_path) == ["a", "d"]
    assert read_run_starts(tmp_path) == [(0, "a"), (10000, "d"), (40000, "a")]
    # commit.txt's line shows every resume, also one that went on with the same code.
    assert describe_run_starts(read_run_starts(tmp_path)) == (
        "a then d from step 10000 then a from step 40000"
    )
    (tmp_path / RUN_COMMITS).write_text("0 x (with uncommitted changes)\n0 y\n")
    assert read_run_commits(tmp_path) == ["y"]
    assert describe_run_starts(read_run_starts(tmp_path)) == "y"


def test_resumed_evaluations_csv_drops_rows_past_the_checkpoint(tiny_models, tmp_path):
    run_dir = tmp_path / "run"
    args = [*_overrides("ppo_state", tiny_models), "--output_dir", str(run_dir)]
    assert main(args) == 0
    # As if killed after an evaluation at 40 that the checkpoint at 32 never saw; the
    # resumed run evaluates at 48 only.
    csv_path = run_dir / EVALUATIONS_CSV
    csv_path.write_text(csv_path.read_text() + "40,0.5,0.5,8,1.0\n")
    assert main([*args, "--total_timesteps", "48", "--resume", "true"]) == 0
    assert [row["step"] for row in read_evaluations(csv_path)] == [16, 32, 48]


def test_a_start_from_step_0_again_sets_the_earlier_evaluations_aside(tiny_models, tmp_path):
    run_dir = tmp_path / "run"
    args = [*_overrides("ppo_state", tiny_models), "--output_dir", str(run_dir)]
    assert main(args) == 0
    # As if stopped before its first checkpoint, after an evaluation (a marker row at 40):
    # the next start finds no checkpoint and starts again from step 0 there.
    csv_path = run_dir / EVALUATIONS_CSV
    earlier = csv_path.read_text() + "40,0.5,0.5,8,1.0\n"
    csv_path.write_text(earlier)
    shutil.rmtree(run_dir / "checkpoints")
    assert main([*args, "--resume", "auto"]) == 0
    starts = json.loads((run_dir / "fingerprint.json").read_text())["starts"]
    assert [start["step"] for start in starts] == [0, 0]
    stamp = starts[1]["started_at"].replace("+00:00", "Z").replace(":", "-")
    (aside,) = run_dir.glob("evaluations.until_*.csv")
    assert aside.name == f"evaluations.until_{stamp}.csv"
    assert aside.read_text() == earlier  # the earlier start's rows, whole
    assert [row["step"] for row in read_evaluations(csv_path)] == [16, 32]
    # A resume from a checkpoint sets nothing aside: its rows are the same life's.
    assert main([*args, "--total_timesteps", "48", "--resume", "true"]) == 0
    assert list(run_dir.glob("evaluations.until_*.csv")) == [aside]
    assert [row["step"] for row in read_evaluations(csv_path)] == [16, 32, 48]


def test_flat_input_normalises_the_state_and_keeps_frames_in_unit_range():
    config, _ = parse_config(
        ["--config", str(CONFIGS / "ppo_image.yaml"), "--env.kwargs.image_size", "32"]
    )
    venv = make_env(config, 1, seed=0, evaluation=False)
    vec_normalize = unwrap_vec_normalize(venv)
    assert list(vec_normalize.obs_rms) == ["observation"]  # not one statistic per pixel
    venv.reset()
    for _ in range(20):
        flat, *_ = venv.step(np.stack([venv.action_space.sample()]))
    raw = vec_normalize.get_original_obs()
    rms = vec_normalize.obs_rms["observation"]
    state = np.clip((raw["observation"] - rms.mean) / np.sqrt(rms.var + 1e-8), -10, 10)
    np.testing.assert_allclose(flat[:, :OBS_DIM], state, rtol=1e-5, atol=1e-5)
    frame = flat[:, OBS_DIM:]
    assert frame.shape == (1, 32 * 32) and frame.min() >= -1 and frame.max() <= 1
    np.testing.assert_array_equal(frame, frames_to_unit_range(raw["achieved_goal"]).reshape(1, -1))
    venv.close()


def test_resume_restores_normalisation_statistics_without_pickle(tmp_path):
    config, _ = parse_config(["--config", str(CONFIGS / "ppo_state.yaml")])
    venv = make_env(config, 1, seed=0, evaluation=False)
    venv.reset()
    for _ in range(5):
        venv.step(np.stack([venv.action_space.sample()]))
    path = tmp_path / "normalization.npz"
    save_normalization(venv, path)
    np.load(path, allow_pickle=False).close()  # plain arrays only
    restored = make_env(config, 1, seed=1, evaluation=True, normalization_path=path)
    np.testing.assert_array_equal(restored.obs_rms.mean, venv.obs_rms.mean)
    np.testing.assert_array_equal(restored.obs_rms.var, venv.obs_rms.var)
    assert restored.ret_rms.count == venv.ret_rms.count
    # Statistics of another layout (here: the state variant's) are refused by name.
    image, _ = parse_config(["--config", str(CONFIGS / "ppo_image.yaml")])
    with pytest.raises(ValueError, match="obs.observation"):
        make_env(image, 1, seed=0, evaluation=True, normalization_path=path)
    for env in (venv, restored):
        env.close()


def test_a_pickled_checkpoint_of_an_older_version_is_refused(tmp_path, capsys):
    run_dir = tmp_path / "run"
    (run_dir / "checkpoints").mkdir(parents=True)
    (run_dir / "checkpoints" / "latest.json").write_text(
        json.dumps({"step": 8, "model": "m.zip", "vecnormalize": "v.pkl"})
    )
    args = ["--config", str(CONFIGS / "ppo_state.yaml"), "--output_dir", str(run_dir)]
    assert main([*args, "--resume", "true"]) == 2
    assert "older version" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args,key",
    [
        (["--env.kwargs.goal_intervl", "5"], "env.kwargs.goal_intervl"),
        (["--env.kwargs.goal_interval", "five"], "env.kwargs.goal_interval"),
        (["--env.kwargs.reward_type", "dense"], "env.kwargs.reward_type"),
        (["--env.kwargs.predictor", "x"], "env.kwargs.predictor"),
        (["--ppo.learning_rat", "0.1"], "learning_rat"),
        (["--env.tasks", "[kettle, oven]"], "env.tasks"),
        (["--policy.net_arch", "{pi: [64], qf: [64]}"], "policy.net_arch"),
        (["--env.vec_env", "forkserver"], "env.vec_env"),
        (["--env.observation_keys", "[observation, subgoal]"], "observation_keys"),
        (["--env.observation_keys", "[observation, observation]"], "env.observation_keys"),
        (
            ["--env.kwargs.goal_source", "none", "--env.kwargs.reward_type", "sparse"],
            "env.observation_keys",
        ),
        (
            ["--env.observation", "dict", "--policy.name", "MultiInputPolicy"],
            "env.observation_keys",
        ),
    ],
)
def test_bad_config_fails_before_training_naming_the_key(args, key, tmp_path, capsys):
    run_dir = tmp_path / "run"
    config = ["--config", str(CONFIGS / "ppo_dreamer.yaml"), "--output_dir", str(run_dir)]
    assert main([*config, *args]) == 2
    assert key in capsys.readouterr().err
    assert not run_dir.exists()


def test_unknown_key_in_yaml_fails_naming_it(tmp_path, capsys):
    config = tmp_path / "bad.yaml"
    # A variant of ppo_state with one misspelt key (the real one is n_steps).
    config.write_text(f"base: {CONFIGS / 'ppo_state.yaml'}\nvariant: bad\nppo:\n  n_step: 16\n")
    assert main(["--config", str(config), "--output_dir", str(tmp_path / "run")]) == 2
    assert "n_step" in capsys.readouterr().err


def test_command_line_overrides_and_run_naming():
    config, _ = parse_config(
        [
            "--config",
            str(CONFIGS / "ppo_dreamer.yaml"),
            "--seed",
            "3",
            "--total_timesteps",
            "200000",
        ]
    )
    assert (config.seed, config.total_timesteps) == (3, 200000)
    assert config.run_dir == Path("runs/ppo_dreamer/seed3")
    assert config.env.kwargs["goal_source"] == "diffusion"
    config, _ = parse_config(
        ["--config", str(CONFIGS / "ppo_state.yaml"), "--output_dir", "runs/x"]
    )
    assert config.run_dir == Path("runs/x")


def test_sac_ent_coef_given_as_a_string_float_is_that_float():
    """A command line's (or a sweep's) ``--sac.ent_coef 0.1`` arrives as the string '0.1'
    (its type is str | float): read as the float, as a YAML 0.1 is, so SB3 gets a float
    and the saved config holds one; 'auto' and 'auto_<x>' stay SB3's strings."""
    sac = ["--config", str(CONFIGS / "sac_state.yaml")]
    for given, expected in (("0.1", 0.1), ("1e-3", 0.001), ("auto", "auto")):
        config, dumped = parse_config([*sac, "--sac.ent_coef", given])
        assert config.sac.ent_coef == expected and type(config.sac.ent_coef) is type(expected)
        assert yaml.safe_load(dumped)["sac"]["ent_coef"] == expected
    config, _ = parse_config([*sac, "--sac.ent_coef", "auto_0.5"])
    assert config.sac.ent_coef == "auto_0.5"
    for bad in ("abc", "nan", "-0.1", "auto_abc", "auto_0", "auto_-1", "auto_nan", "auto_"):
        with pytest.raises(ValueError, match=r"sac.ent_coef must be a float >= 0, 'auto' or "):
            parse_config([*sac, "--sac.ent_coef", bad])


def test_paper_four_task_set_is_a_config_switch():
    tasks = "[" + ", ".join(PAPER_TASKS) + "]"
    config, _ = parse_config(
        ["--config", str(CONFIGS / "ppo_state.yaml"), "--env.tasks", tasks,
         "--env.max_episode_steps", "280"]
    )  # fmt: skip
    assert config.env.tasks == ["microwave", "kettle", "bottom burner", "light switch"]


@pytest.mark.parametrize("variant", VARIANTS)
def test_shipped_configs_keep_the_paper_ppo_hyperparameters(variant):
    config, _ = parse_config(["--config", str(CONFIGS / f"{variant}.yaml")])
    assert config.env.tasks == ["kettle"]
    if config.algo == "ppo":
        ppo = config.ppo
        assert (ppo.learning_rate, ppo.gamma, ppo.gae_lambda) == (3e-4, 0.99, 0.95)
        assert ppo.n_steps * config.env.n_envs == 2048  # the paper's rollout per update
        assert (ppo.batch_size, ppo.n_epochs, ppo.clip_range, ppo.ent_coef) == (64, 10, 0.2, 0.01)
        assert config.policy.net_arch == {"pi": [256, 256], "vf": [256, 256]}
        assert config.env.normalize


def test_state_variant_trains_in_subprocess_envs(tiny_models, tmp_path):
    run_dir = tmp_path / "run"
    args = [*_overrides("ppo_state", tiny_models), "--output_dir", str(run_dir)]
    assert main([*args, "--env.n_envs", "2", "--env.vec_env", "subproc", "--ppo.n_steps", "8"]) == 0
    steps = [event.step for event in _events(run_dir).Scalars("eval/success_rate")]
    assert steps == [16, 32]


def _worst_case_eval_fraction(config, total_timesteps: int) -> float:
    """Evaluation env steps ÷ training env steps when no episode ends early."""
    chunk = config.ppo.n_steps * config.env.n_envs if config.algo == "ppo" else 1
    trained = -(-total_timesteps // chunk) * chunk  # learn() finishes its last rollout
    evaluations = trained // config.eval.freq + (trained % config.eval.freq != 0)
    gifs = trained // config.eval.gif_freq if config.eval.gif_freq else 0
    episode = config.env.max_episode_steps
    return (evaluations * config.eval.episodes + gifs) * episode / trained


@pytest.mark.parametrize("variant", VARIANTS)
def test_shipped_evaluation_costs_at_most_a_fifth_of_training(variant):
    config, _ = parse_config(["--config", str(CONFIGS / f"{variant}.yaml")])
    for total in (config.total_timesteps, 150_000):
        assert _worst_case_eval_fraction(config, total) <= 0.20, total


def test_her_relabelled_rewards_keep_the_sparse_term(tiny_models, monkeypatch):
    """SAC + HER on pixel+sparse: every sampled reward, real or relabelled, is the env's
    compute_reward of that transition, sparse term included."""
    from gymnasium_robotics.envs.franka_kitchen.kitchen_env import KitchenEnv

    kitchen_step = KitchenEnv.step

    def step_with_frequent_task_reward(self, action):
        # Random actions never finish the kettle: pay the "task" reward on about half of
        # the steps instead, by a rule the test can recompute from the next state.
        observation, _, terminated, truncated, info = kitchen_step(self, action)
        return observation, float(observation["observation"][9] > 0), terminated, truncated, info

    monkeypatch.setattr(KitchenEnv, "step", step_with_frequent_task_reward)
    config, _ = parse_config(
        [*_overrides("sac_her_dreamer", tiny_models), "--env.kwargs.reward_type", "pixel+sparse"]
    )
    venv = make_env(config, 1, seed=0, evaluation=False)
    model = build_model(config, venv)
    model.set_logger(silent_logger())  # no SB3-* folder in /tmp
    model.learn(64)
    buffer = model.replay_buffer
    assert buffer.copy_info_dict

    def check(samples) -> bool:
        next_obs = {key: value.numpy() for key, value in samples.next_observations.items()}
        infos = [{"sparse_reward": float(state[9] > 0)} for state in next_obs["observation"]]
        expected = venv.env_method(
            "compute_reward",
            next_obs["achieved_goal"],
            samples.observations["desired_goal"].numpy(),
            infos,
            indices=[0],
        )[0]
        assert 0 < np.mean([info["sparse_reward"] for info in infos]) < 1
        return np.allclose(samples.rewards.numpy()[:, 0], expected, atol=1e-5)

    assert check(buffer.sample(256))
    buffer.copy_info_dict = False  # SB3's default: relabelled transitions lose the term
    assert not check(buffer.sample(256))
    venv.close()


def test_bfloat16_first_layers_keep_float32_weights_and_the_float32_gradient(tiny_models):
    """policy.first_layer_dtype bfloat16 rounds the product of the layers that read the
    features, nothing else: the weights, the state dict and the optimizers' parameters
    are the float32 model's, and Q-values and gradients stay close to float32's."""
    import torch

    args = _overrides("sac_her_dreamer", tiny_models)
    models = {}
    for dtype in ("float32", "bfloat16"):
        config, _ = parse_config([*args, "--policy.first_layer_dtype", dtype])
        venv = make_env(config, 1, seed=0, evaluation=False)
        models[dtype] = build_model(config, venv)
        venv.close()
    full, mixed = models["float32"].policy, models["bfloat16"].policy

    def in_bfloat16(policy) -> set[str]:
        return {
            name
            for name, module in policy.named_modules()
            if getattr(module, "compute_dtype", None) == torch.bfloat16
        }

    assert in_bfloat16(mixed) == {
        "actor.latent_pi.0",
        *(f"{critic}.qf{k}.0" for critic in ("critic", "critic_target") for k in (0, 1)),
    }
    assert in_bfloat16(full) == set()
    state = full.state_dict()
    assert {key: value.dtype for key, value in mixed.state_dict().items()} == {
        key: value.dtype for key, value in state.items()
    }
    mixed.load_state_dict(state)  # the same weights in both from here on
    for module in (mixed.actor, mixed.critic):
        held = {id(p) for group in module.optimizer.param_groups for p in group["params"]}
        assert held == {id(p) for p in module.parameters()}

    torch.manual_seed(0)
    space = models["float32"].observation_space
    batch = [space.sample() for _ in range(64)]
    observations = {key: np.stack([obs[key] for obs in batch]) for key in space.spaces}
    actions = torch.rand(64, 9) * 2 - 1
    q_values, gradients = {}, {}
    for dtype, policy in (("float32", full), ("bfloat16", mixed)):
        features, _ = policy.obs_to_tensor(observations)
        policy.critic.zero_grad()
        q = torch.cat(policy.critic(features, actions), dim=1)
        q.sum().backward()
        q_values[dtype] = q.detach()
        gradients[dtype] = torch.cat([p.grad.flatten() for p in policy.critic.parameters()])
    error = (q_values["bfloat16"] - q_values["float32"]).abs().max()
    assert 0 < error < 1e-2 * q_values["float32"].abs().max()  # rounded, and only a little
    cosine = torch.nn.functional.cosine_similarity(
        gradients["bfloat16"], gradients["float32"], dim=0
    )
    assert cosine > 0.999


@pytest.mark.parametrize("dtype", ["float32", "bfloat16"])
def test_input_linear_gradients_are_autograds_less_the_grad_free_columns(dtype):
    import torch

    from src.rl.policies import InputLinear

    compute = getattr(torch, dtype)
    generator = torch.Generator().manual_seed(0)
    reference = torch.nn.Linear(12, 5)
    layer = InputLinear(12, 5, dtype=compute, grad_free=9)
    layer.load_state_dict(reference.state_dict())
    grad = torch.randn(7, 5, generator=generator)
    inputs = {}
    for name, module in (("reference", reference), ("layer", layer)):
        x = torch.randn(7, 12, generator=torch.Generator().manual_seed(1), requires_grad=True)
        if name == "reference":  # the bfloat16 product as autograd differentiates it
            out = torch.nn.functional.linear(
                x.to(compute), module.weight.to(compute), module.bias.to(compute)
            ).float()
        else:
            out = module(x)
        out.backward(grad)
        inputs[name] = (out.detach(), x.grad)
    torch.testing.assert_close(inputs["layer"][0], inputs["reference"][0], rtol=0, atol=0)
    torch.testing.assert_close(layer.weight.grad, reference.weight.grad, rtol=0, atol=0)
    torch.testing.assert_close(layer.bias.grad, reference.bias.grad, rtol=0, atol=0)
    grad_x, reference_grad_x = inputs["layer"][1], inputs["reference"][1]
    assert not grad_x[:, :9].any()  # never computed
    # A product over a slice of the weights: its float32 sums may differ in the last bit,
    # which can move a bfloat16 rounding by one step (2^-8).
    tolerance = {"float32": 1e-6, "bfloat16": 2**-8}[dtype]
    torch.testing.assert_close(
        grad_x[:, 9:], reference_grad_x[:, 9:], rtol=tolerance, atol=tolerance
    )


def test_lean_actor_update_gives_sb3s_update_without_the_unused_gradients(tiny_models):
    """policy.lean_actor_update: SAC's updates (actor, critic, targets, entropy) are those
    of SB3's own computation, but the actor's loss leaves no gradient on the critic's
    weights, and the critic's first layers differentiate only the actions' columns."""
    import torch

    from src.rl.policies import InputLinear
    from src.rl.runs.replay_buffer import load_replay_buffer, save_replay_buffer

    args = _overrides("sac_her_dreamer", tiny_models)
    models = {}
    for lean in ("true", "false"):
        # float32 on every CPU ("auto" would be bfloat16 on one with AMX): one product
        # over a slice of the weights may round differently in bfloat16.
        overrides = ["--policy.first_layer_dtype", "float32", "--policy.lean_actor_update", lean]
        config, _ = parse_config([*args, *overrides])
        venv = make_env(config, 1, seed=0, evaluation=False)
        models[lean] = build_model(config, venv)
    lean, plain = models["true"], models["false"]
    for index in (0, 1):
        first = lean.critic.q_networks[index][0]
        assert (
            isinstance(first, InputLinear)
            and first.grad_free == lean.critic.features_extractor.features_dim
        )
        assert type(plain.critic.q_networks[index][0]) is torch.nn.Linear
    plain.policy.load_state_dict(lean.policy.state_dict())
    plain.log_ent_coef.data.copy_(lean.log_ent_coef.data)
    plain.learning_starts = 10**9  # collect without updating
    plain.set_logger(silent_logger())  # no SB3-* folder in /tmp
    plain.learn(40)
    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / "buffer.npz"
        save_replay_buffer(plain.replay_buffer, path)
        load_replay_buffer(lean.replay_buffer, path)
    lean.set_logger(silent_logger())  # train() records its losses
    for model in (lean, plain):
        model._current_progress_remaining = 1.0
        np.random.seed(0)  # the buffer's samples
        torch.manual_seed(0)  # the actor's actions
        model.train(gradient_steps=3, batch_size=8)
    for part in ("actor", "critic", "critic_target"):
        for (name, value), other in zip(
            getattr(lean, part).state_dict().items(),
            getattr(plain, part).state_dict().values(),
            strict=True,
        ):
            torch.testing.assert_close(value, other, rtol=1e-5, atol=1e-6, msg=f"{part}.{name}")
    torch.testing.assert_close(lean.log_ent_coef, plain.log_ent_coef)
    # The critic's gradients of the last update: its loss's alone (lean), or with the
    # actor's loss added on top (SB3). Its weights require gradients again either way.
    pairs = list(zip(lean.critic.parameters(), plain.critic.parameters(), strict=True))
    assert all(held.requires_grad for held, _ in pairs)
    assert not all(torch.allclose(held.grad, other.grad) for held, other in pairs)
    for model in models.values():
        model.get_env().close()


def test_training_flushes_denormals_in_every_torch_thread():
    """configure_torch, as rl training calls it first: a parallel operation on denormal
    floats gives zeros in the OpenMP worker threads too, not only in the calling thread
    (Adam moments that decayed there made sac_her_dreamer's optimizer steps 7x slower).
    In a fresh process: torch's thread pool is started once per process."""
    import subprocess
    import sys

    denormals = "x = torch.full((8_000_000,), 1e-39)\n"  # stored, not computed: kept
    count = "print(int((x * 1.0 != 0).sum()), torch.get_num_threads())\n"
    codes = {
        "as training": "from src.rl.factories import configure_torch\nconfigure_torch(2)\n"
        + denormals
        + count,
        # What the order guards against: the pool started before flushing is asked for,
        # so only the calling thread flushes.
        "too late": "torch.set_num_threads(2)\n"
        + denormals
        + "x * 1.0\ntorch.set_flush_denormal(True)\n"
        + count,
    }
    root = Path(__file__).resolve().parents[1]
    counts = {}
    for name, code in codes.items():
        result = subprocess.run(
            [sys.executable, "-c", "import torch\n" + code],
            cwd=root,
            capture_output=True,
            text=True,
            check=True,
        )
        counts[name] = [int(word) for word in result.stdout.split()]
    assert counts["as training"] == [0, 2]
    assert 0 < counts["too late"][0] < 8_000_000 and counts["too late"][1] == 2


def test_bench_train_runs_in_a_tiny_form(tiny_models, capsys):
    from src.bench import train as bench_train

    args = ["--n_steps", "16", "--rollouts", "2", "--max_episode_steps", "8"]
    # In this process: worker processes' start-up was most of this test's time, and
    # test_bench_train_compares_env_layouts runs the shipped subproc layout.
    args += ["--vec_env", "dummy", "--imagination", "batched", "in_env", "--runtime", "torch"]
    assert bench_train.main([*args, "--checkpoint", str(tiny_models[32])]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    rows = report["rows"]
    variants = [row["variant"] for row in rows]
    assert variants == ["ppo_state", "ppo_image", "ppo_dreamer", "ppo_dreamer"]
    assert report["imagination"] == ["", "", "batched", "in_env"]
    assert [row["runtime"] for row in rows] == ["", "", "torch", "torch"]
    assert report["vec_env"] == ["dummy"] * 4
    # 2 rollouts of 16 steps per env, with the configs' own env count.
    assert all(row["env_steps"] == 2 * 16 * row["n_envs"] for row in rows)
    assert all(row["env_steps_per_s"] > 0 for row in rows)
    # Each rate is the run's env steps over its seconds (train_s is rounded to 0.01 s, the
    # rate to 0.01 steps/s), and ratio_vs_state that rate over ppo_state's (to 0.001).
    state_rate = rows[0]["env_steps_per_s"]
    for row in rows:
        fastest = row["env_steps"] / max(row["train_s"] - 0.005, 1e-9)
        slowest = row["env_steps"] / (row["train_s"] + 0.005)
        assert slowest - 0.005 <= row["env_steps_per_s"] <= fastest + 0.005, row
        wanted = row["env_steps_per_s"] / state_rate
        assert row["ratio_vs_state"] == pytest.approx(wanted, abs=5.001e-4), row
    # The headline is the first ppo_dreamer row: the first layout asked for, batched.
    first_dreamer = next(row for row in rows if row["variant"] == "ppo_dreamer")
    assert first_dreamer["imagination"] == "batched"
    assert report["dreamer_steps_per_s"] == first_dreamer["env_steps_per_s"]
    assert report["dreamer_ratio"] == pytest.approx(
        report["dreamer_steps_per_s"] / state_rate, abs=5.001e-4
    )


def test_task_completion_replays_each_runs_final_evaluation(tiny_models, tmp_path, capsys):
    """scripts/analysis/task_completion.py: a study's runs, their last checkpoints on
    their own evaluation episodes, give back the figures training recorded, task by task."""
    module = load_analysis_script("task_completion")

    root = tmp_path / "runs" / "study"
    two_tasks = ["--env.tasks", "[microwave, kettle]", "--seed", "3"]
    for variant in ("ppo_state", "ppo_dreamer"):
        run_dir = root / variant / "seed3"
        args = [*_overrides(variant, tiny_models), *two_tasks, "--output_dir", str(run_dir)]
        assert main(args) == 0
    capsys.readouterr()
    out = tmp_path / "task_completion.json"
    assert module.main([str(root), "--out", str(out)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    summary = json.loads(lines[-1])
    assert summary == json.loads(out.read_text())
    assert summary["tasks"] == ["microwave", "kettle"] and summary["all_replayed"]
    assert set(summary["variants"]) == {"ppo_state", "ppo_dreamer"}
    for variant in summary["variants"].values():
        assert variant["runs"] == 1 and set(variant) == {"runs", "microwave", "kettle"}
    assert sum(" True " in line for line in lines) == 2  # each run's row: replayed
    # Every run's row too, to keep beside the study's results.
    assert [(run["variant"], run["run"], run["replayed"]) for run in summary["runs"]] == [
        ("ppo_dreamer", "seed3", True),
        ("ppo_state", "seed3", True),
    ]
    for run in summary["runs"]:
        assert run["sparse_return"] == run["microwave"] + run["kettle"]
        assert run["step"] == 32 and run["episodes"] == 1  # TINY's budget and evaluation

    # A run's recorded evaluation that its checkpoint does not give back is reported so.
    csv = root / "ppo_state" / "seed3" / EVALUATIONS_CSV
    rows = read_evaluations(csv)
    rows[-1]["sparse_return"] = 1.0
    with csv.open("w") as handle:
        handle.write(",".join(EVALUATION_COLUMNS) + "\n")
        for row in rows:
            handle.write(",".join(str(row[column]) for column in EVALUATION_COLUMNS) + "\n")
    assert module.main([str(root)]) == 0
    assert not json.loads(capsys.readouterr().out.strip().splitlines()[-1])["all_replayed"]

    assert module.main([str(tmp_path / "nothing")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_evaluate_scores_a_saved_policy_and_writes_a_gif(tiny_models, tmp_path, capsys):
    import imageio.v3 as iio

    from src.rl import evaluate

    run_dir = tmp_path / "ppo_dreamer" / "seed0"
    assert main([*_overrides("ppo_dreamer", tiny_models), "--output_dir", str(run_dir)]) == 0
    capsys.readouterr()
    gif = tmp_path / "rollout.gif"
    args = ["--episodes", "2", "--seed", "3"]
    assert evaluate.main(["--policy", str(run_dir), *args, "--gif", str(gif)]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (report["variant"], report["episodes"], report["episode_length"]) == (
        "ppo_dreamer",
        2,
        8,
    )
    # 8 steps are too few to move the kettle (the shipped agent's fastest episodes take
    # 16), so neither episode succeeds, and the kitchen's reward paid nothing.
    assert report["success_rate"] == report["sparse_return"] == 0.0
    assert report["task_completion"] == {"kettle": 0.0}
    # The env's own reward beside the kitchen's: ppo_dreamer's pixel reward, ≤ 0, over
    # two episodes of 8 steps each.
    assert report["return"] < 0
    assert report["reward_per_step"] == pytest.approx(report["return"] / 8)
    # One 8-step episode: the view after reset and after each of its first 7 steps (the
    # 8th ends it), current | subgoal side by side, upscaled 2x.
    assert iio.imread(gif).shape == (8, 64, 128, 3)

    # Scored by another reward: the same policy acting on the same frames, so the same
    # episodes, now paid the sparse kitchen reward instead of the pixel distance.
    from src.rl.playback import play_episodes

    model, env, experiment, _ = evaluate.load_policy(run_dir, 3, reward_type="sparse")
    assert experiment.env.kwargs["reward_type"] == "sparse"
    played = play_episodes(model, env, 2, 3, deterministic=True)
    env.close()
    assert np.mean(played.successes) == report["success_rate"]
    assert played.returns == pytest.approx(played.sparse_returns)
    assert np.mean(played.sparse_returns) == pytest.approx(report["sparse_return"])
    state_config = Path(__file__).parents[1] / "configs" / "rl" / "ppo_state.yaml"
    with pytest.raises(ValueError, match="FrankaKitchen-v1, which has no reward_type"):
        evaluate.load_policy(run_dir, 3, config=state_config, reward_type="sparse")

    # Exported: <name>.zip (the policy alone) beside <name>.yaml and <name>.npz; the
    # same score as the checkpoint it comes from.
    from src.rl import export_policy

    checkpoint = run_dir / "checkpoints" / "model_000000032.zip"
    exported = tmp_path / "shipped" / "policy.zip"
    assert export_policy.main(["--policy", str(checkpoint), "--out", str(exported)]) == 0
    capsys.readouterr()
    with zipfile.ZipFile(exported) as archive:
        assert sorted(n for n in archive.namelist() if n.endswith(".pth")) == ["policy.pth"]
        data = json.loads(archive.read("data"))
    assert not any(isinstance(v, dict) and ":serialized:" in v for v in data.values())
    assert (data["num_timesteps"], data["source"]["step"]) == (32, 32)
    assert exported.stat().st_size < checkpoint.stat().st_size / 2  # no Adam moments
    shipped_config = parse_config(["--config", str(exported.with_suffix(".yaml"))])[0]
    assert shipped_config.variant == "ppo_dreamer" and "output_dir" not in (
        exported.with_suffix(".yaml").read_text()
    )
    for policy in (checkpoint, exported):
        assert evaluate.main(["--policy", str(policy), *args]) == 0
        again = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert again["success_rate"] == report["success_rate"]
        assert again["sparse_return"] == report["sparse_return"]

    # quickstart's rollout with that agent at the controls: the same episodes as
    # evaluate's, in the config's mode, the first recorded as current | subgoal.
    from src.quickstart import GIF_SCALE, policy_rollout

    summary = policy_rollout(tmp_path / "quickstart.gif", exported, seed=3, episodes=2)
    assert summary["tasks"] == ["kettle"]
    assert [e["steps"] for e in summary["episodes"]] == [8, 8]
    assert [e["done_at"] for e in summary["episodes"]] == [{}, {}]  # kettle not done
    assert iio.imread(tmp_path / "quickstart.gif").shape == (8, 32 * GIF_SCALE, 64 * GIF_SCALE, 3)

    # A sampling policy replays too: the seed fixes its action draws (the GIFs show the
    # arm where those actions moved it).
    sampled = [tmp_path / "sampled_a.gif", tmp_path / "sampled_b.gif"]
    for path in sampled:
        evaluate.evaluate_policy(exported, 1, 3, gif=path, deterministic=False)
    assert np.array_equal(iio.imread(sampled[0]), iio.imread(sampled[1]))

    exported.with_suffix(".npz").unlink()
    assert evaluate.main(["--policy", str(exported), *args]) == 2
    assert "no saved statistics" in capsys.readouterr().err
    assert export_policy.main(["--policy", str(checkpoint), "--out", str(tmp_path / "p.pt")]) == 2
    assert "expected a path ending in .zip" in capsys.readouterr().err


def test_reward_alignment_pays_every_policy_the_configs_reward(
    tiny_models, tmp_path, monkeypatch, capsys
):
    import sys

    import yaml

    # A policy trained on the sparse reward, scored by the pixel reward of the same env.
    run_dir = tmp_path / "ppo_dreamer_input" / "seed0"
    assert main([*_overrides("ppo_dreamer_input", tiny_models), "--output_dir", str(run_dir)]) == 0
    capsys.readouterr()
    own = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert own["env"]["kwargs"]["reward_type"] == "sparse"

    def config_with(**kwargs) -> str:
        changed = {**own, "env": {**own["env"], "kwargs": {**own["env"]["kwargs"], **kwargs}}}
        path = tmp_path / f"{'_'.join(kwargs)}.yaml"
        path.write_text(yaml.safe_dump(changed))
        return str(path)

    module = load_analysis_script("reward_alignment")
    args = ["--episodes", "1", "--seed", "3", "--policies", str(run_dir)]
    pixel = config_with(reward_type="pixel")
    monkeypatch.setattr(sys, "argv", ["reward_alignment.py", "--config", pixel, *args])
    module.main()
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    rows = {row["behaviour"]: row for row in report["rows"]}
    assert list(rows) == ["expert", "still", "random", str(run_dir)]
    # Minus a pixel distance every step: below zero, where its own reward pays ≥ 0.
    assert rows[str(run_dir)]["return"] < 0
    assert rows[str(run_dir)]["length"] == 8

    # Anything else of the env differs (here the dream's interval): it would act on other
    # frames, so the script refuses in one line.
    other = config_with(reward_type="pixel", goal_interval=3)
    monkeypatch.setattr(sys, "argv", ["reward_alignment.py", "--config", other, *args])
    with pytest.raises(ValueError, match="trained in another env") as refused:
        module.main()
    assert "env.kwargs.goal_interval: 5 for the policy, 3 in the config" in str(refused.value)


def test_play_episodes_sums_the_env_reward_and_passes_episode_starts():
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    from src.rl.playback import play_episodes

    class Countdown(gym.Env):
        """Rewards 1, 2, 3 with a sparse 1 at the end: episodes of 3 steps, successful."""

        observation_space = gym.spaces.Box(-1, 1, (1,))
        action_space = gym.spaces.Box(-1, 1, (1,))

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            self.t = 0
            return np.zeros(1, np.float32), {}

        def step(self, action):
            self.t += 1
            info = {"is_success": self.t == 3, "sparse_reward": float(self.t == 3)}
            return np.zeros(1, np.float32), float(self.t), self.t == 3, False, info

    class Recorder:
        """SB3's predict signature; keeps what it was given and threads a counter state."""

        def __init__(self):
            self.starts, self.states = [], []

        def predict(self, observation, state=None, episode_start=None, deterministic=False):
            self.starts.append(bool(episode_start[0]))
            self.states.append(state)
            return np.zeros((1, 1), np.float32), (0 if state is None else state + 1)

    recorder = Recorder()
    played = play_episodes(recorder, DummyVecEnv([Countdown]), episodes=2, seed=0)
    assert played.rewards == [[1.0, 2.0, 3.0]] * 2
    assert played.returns == [6.0, 6.0] and played.sparse_returns == [1.0, 1.0]
    assert played.reward_per_step == 2.0
    assert played.lengths == [3, 3] and played.successes == [1.0, 1.0]
    assert recorder.starts == [True, False, False, True, False, False]
    assert recorder.states == [None, 0, 1, 2, 3, 4]  # what predict returned, passed back


def test_the_shipped_agent_fits_its_config_and_acts():
    from src.rl.evaluate import SHIPPED_POLICY, load_policy

    model, env, config, _ = load_policy(SHIPPED_POLICY, seed=0)
    assert config.variant == "ppo_dreamer" and config.env.tasks == ["kettle"]
    # It acts as it was selected: sampling its actions (checkpoints/README.md).
    assert config.eval.deterministic is False
    # The shipped weights, not a fresh initialisation (std 1 on every joint): the action
    # std per joint that checkpoints/README.md quotes, 1.13-1.48, 1.28 on average.
    std = model.policy.log_std.exp().detach().numpy()
    assert 1.125 <= std.min() and std.max() <= 1.485
    assert std.mean() == pytest.approx(1.28, abs=0.005)
    observation = env.reset()
    for _ in range(3):
        mean_action, _ = model.predict(observation, deterministic=True)
        action, _ = model.predict(observation, deterministic=config.eval.deterministic)
        assert not np.allclose(action, mean_action)
        observation, *_ = env.step(action)
    env.close()


def test_a_policy_missing_weights_is_refused_not_loaded_half(tiny_models, tmp_path):
    from stable_baselines3.common.save_util import save_to_zip_file

    from src.rl.runs.checkpoints import load_model_checkpoint

    config, _ = parse_config(["--config", str(CONFIGS / "ppo_state.yaml"), *TINY])
    env = make_env(config, 1, 0, evaluation=True)
    model = build_model(config, env)
    weights = model.policy.state_dict()
    weights.pop(next(iter(weights)))
    path = tmp_path / "policy.zip"
    counters = {"num_timesteps": 0, "_n_updates": 0, "_episode_num": 0}
    save_to_zip_file(path, data=counters, params={"policy": weights})
    with pytest.raises(ValueError, match="does not fit the model"):
        load_model_checkpoint(model, path, policy_only=True)
    save_to_zip_file(path, data=counters, params={"other": weights})
    with pytest.raises(ValueError, match="holds no policy weights"):
        load_model_checkpoint(model, path, policy_only=True)
    env.close()


def test_bench_train_compares_env_layouts(tiny_models, capsys):
    from src.bench import train as bench_train

    args = ["--n_steps", "16", "--rollouts", "2", "--max_episode_steps", "8"]
    models = [str(tiny_models[32]), str(tiny_models[64])]
    args += ["--n_envs", "2", "--vec_env", "subproc", "--checkpoint", *models]
    # ppo_state and the two dreamer rows: a ppo_image row would add two more workers'
    # start-up and nothing that the layouts are compared by.
    assert bench_train.main([*args, "--variants", "ppo_dreamer"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["n_envs"] == [2, 2, 2] and report["vec_env"] == ["subproc"] * 3
    assert all(row["env_steps"] == 64 for row in report["rows"])  # 2 rollouts × 16 × 2 envs
    # One ppo_dreamer row per subgoal model, in the order given; the ratio is the first's.
    assert [row["checkpoint"] for row in report["rows"]] == ["", *models]
    # The env's default runtime, resolved: ONNX Runtime for ppo_dreamer's float32 dreams.
    assert [row["runtime"] for row in report["rows"]] == ["", "onnx", "onnx"]
    assert report["dreamer_ratio"] == report["rows"][1]["ratio_vs_state"]
