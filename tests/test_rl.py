"""RL training from the shipped configs: tiny runs, resume, config errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from src.rl.config import PAPER_TASKS, parse_config
from src.rl.train import main

CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "rl"
VARIANTS = (
    "ppo_state",
    "ppo_image",
    "ppo_dreamer",
    "ppo_dreamer_cnn",
    "sac_state",
    "sac_her_dreamer",
)
# A few dozen env steps: two evaluations, a checkpoint, a GIF.
TINY = [
    "--total_timesteps", "32",
    "--env.max_episode_steps", "8",
    "--eval.freq", "16",
    "--eval.episodes", "1",
    "--eval.gif_freq", "32",
    "--checkpoint_freq", "16",
    "--progress_bar", "false",
]  # fmt: skip
TINY_ALGO = {
    "ppo": ["--ppo.n_steps", "16", "--ppo.batch_size", "16", "--ppo.n_epochs", "1"],
    "sac": ["--sac.learning_starts", "8", "--sac.buffer_size", "200", "--sac.batch_size", "8"],
}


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


@pytest.mark.parametrize("variant", VARIANTS)
def test_shipped_config_trains_and_logs_eval_metrics(variant, tiny_models, tmp_path):
    run_dir = tmp_path / variant / "seed0"
    assert main([*_overrides(variant, tiny_models), "--output_dir", str(run_dir)]) == 0

    events = _events(run_dir)
    scalars = events.Tags()["scalars"]
    for tag in ("eval/success_rate", "eval/sparse_return", "eval/episode_length", "time/elapsed_s"):
        assert tag in scalars, tag
    assert [event.step for event in events.Scalars("eval/success_rate")] == [16, 32]
    assert "hyperparameters/text_summary" in events.Tags()["tensors"]
    if variant in ("ppo_state", "sac_state"):
        assert "eval/frames" not in events.Tags()["images"]
    else:  # current | imagined | reached, side by side
        image = events.Images("eval/frames")[-1]
        assert image.width == 3 * image.height
    assert json.loads((run_dir / "checkpoints" / "latest.json").read_text())["step"] == 32
    assert (run_dir / "gifs" / "step_000000032.gif").is_file()
    assert parse_config(["--config", str(run_dir / "config.yaml")])[0].variant == variant


def test_resume_continues_the_step_count(tiny_models, tmp_path):
    run_dir = tmp_path / "run"
    args = [*_overrides("ppo_state", tiny_models), "--output_dir", str(run_dir)]
    assert main(args) == 0
    # A second run into the same directory must not silently start over.
    assert main([*args, "--total_timesteps", "64"]) == 2
    assert main([*args, "--total_timesteps", "64", "--resume", "true"]) == 0

    steps = [event.step for event in _events(run_dir).Scalars("eval/success_rate")]
    assert steps == [16, 32, 48, 64]
    checkpoint = json.loads((run_dir / "checkpoints" / "latest.json").read_text())
    assert checkpoint["step"] == 64
    assert sorted(p.name for p in (run_dir / "checkpoints").iterdir()) == [
        "latest.json",
        "model_000000064.zip",
        "vecnormalize_000000064.pkl",
    ]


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
    text = (CONFIGS / "ppo_state.yaml").read_text().replace("ppo:\n", "ppo:\n  n_step: 16\n")
    config.write_text(text)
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
        assert (ppo.learning_rate, ppo.gamma, ppo.gae_lambda, ppo.n_steps) == (
            3e-4,
            0.99,
            0.95,
            2048,
        )
        assert (ppo.batch_size, ppo.n_epochs, ppo.clip_range, ppo.ent_coef) == (64, 10, 0.2, 0.01)
        assert config.policy.net_arch == {"pi": [256, 256], "vf": [256, 256]}
        assert config.env.normalize


def test_state_variant_trains_in_subprocess_envs(tiny_models, tmp_path):
    run_dir = tmp_path / "run"
    args = [*_overrides("ppo_state", tiny_models), "--output_dir", str(run_dir)]
    assert main([*args, "--env.n_envs", "2", "--env.vec_env", "subproc", "--ppo.n_steps", "8"]) == 0
    steps = [event.step for event in _events(run_dir).Scalars("eval/success_rate")]
    assert steps == [16, 32]
