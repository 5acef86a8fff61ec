"""One source per setting: the RL variants composed from bases (``base:``, one file or a
list) and the diffusion presets without their copies resolve to the settings they had as
whole files, a broken chain of bases fails naming the file, every shipped RL variant and
sweep parses, and a run without a variant's file is refused."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from src.cli import main as cli_main
from src.diffusion.cli import main as diffusion_cli
from src.rl.config import build_parser, parse_config
from src.rl.train import main as rl_main
from src.study import sweep

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs" / "rl"
OVERLAYS = CONFIGS / "overlays"
SWEEPS = REPO / "configs" / "sweeps"
DIFFUSION_CONFIGS = REPO / "configs" / "diffusion"
# Every shipped variant and sweep, found by glob: a new file is covered without a list.
RL_VARIANTS = sorted(CONFIGS.glob("*.yaml"))
SWEEP_CONFIGS = sorted(SWEEPS.glob("*.yaml"))
# What the four-task overlay changes in the kettle variant it is listed after (the
# protocol of results/four_tasks/PLAN.md).
FOUR_TASKS = {
    "env.tasks": ["microwave", "kettle", "bottom burner", "light switch"],
    "env.max_episode_steps": 600,
    "eval.freq": 32768,
}
# Each RL variant's resolved config (parse_config's dump) when every variant was a whole
# file, recorded before they were composed from configs/rl/base/.
RESOLVED_BEFORE = REPO / "tests" / "data" / "rl_configs_resolved.json"
# The only RL settings changed on purpose since then, key -> (before, now): the configs'
# budget is the study's (configs/sweeps/figure4.yaml runs 150k steps).
DELIBERATE_CHANGES = {"total_timesteps": (100_000, 150_000)}
# Settings added on purpose since then, to the variants that dream with the shipped model
# (configs/rl/ppo_dreamer.yaml and those built on it): float32 dreams on every CPU.
DELIBERATE_ADDITIONS = {"env.kwargs.sampler_precision": 32}
DREAMING_FROM_PPO_DREAMER = (
    "ppo_dreamer",
    "ppo_dreamer_cnn",
    "ppo_dreamer_input",
    "ppo_dreamer_reward",
    "ppo_dreamer_sparse",
)
# Per diffusion preset (its --config files, in order): every value its files set, as
# ``fit --print_config`` resolved it before the presets lost their copies. Keys the files
# never set are library defaults, left out so that a new parameter with a default in
# Lightning or in the project's classes does not count as a change of preset.
PRINTED_BEFORE = REPO / "tests" / "data" / "diffusion_configs_printed.json"


def resolved(path: Path, *overrides: str) -> dict:
    return yaml.safe_load(parse_config(["--config", str(path), *overrides])[1])


@pytest.mark.parametrize("path", RL_VARIANTS, ids=lambda path: path.stem)
def test_every_variant_parses_and_runs_under_its_own_name(path):
    """Each configs/rl/*.yaml parses, and its runs go to runs/<its file name>/: a variant
    that took another's name (from a base, or a copy) would resume that one's runs."""
    config, dumped = parse_config(["--config", str(path)])
    assert config.variant == path.stem
    assert config.run_dir == Path("runs") / path.stem / f"seed{config.seed}"
    assert "base" not in yaml.safe_load(dumped)


@pytest.mark.parametrize("path", SWEEP_CONFIGS, ids=lambda path: path.stem)
def test_every_sweep_plans_its_trials_and_writes_nothing(path, tmp_path, monkeypatch):
    """Each configs/sweeps/*.yaml plans as ``sweep --status`` does, with every trial's
    rl options parsed, and writes nothing: over empty directories every trial is new."""
    monkeypatch.chdir(REPO)  # the variants' paths in a sweep are relative to the checkout
    runs, results = tmp_path / "runs", tmp_path / "results"
    config, _, _ = sweep.parse(
        ["--config", str(path), "--output_root", str(runs), "--results_dir", str(results)]
    )
    trials = sweep.plan(config)
    expected = sorted(
        (parse_config(["--config", spec.config])[0].variant, seed)
        for spec in config.variants
        for seed in spec.seeds
    )
    assert sorted((trial.variant, trial.seed) for trial in trials) == expected
    assert {trial.status for trial in trials} == {"new"}
    assert all(trial.run_dir.is_relative_to(runs.resolve()) for trial in trials)
    assert list(tmp_path.iterdir()) == []


def flatten(values: dict, prefix: str = "") -> dict:
    """``{"a.b": leaf}``; a list of mappings becomes ``a.#`` (its length) and ``a.0.…``."""
    flat = {}
    for key, value in values.items():
        path = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten(value, f"{path}."))
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            flat[f"{path}.#"] = len(value)
            for index, item in enumerate(value):
                flat.update(flatten(item, f"{path}.{index}."))
        else:
            flat[path] = value
    return flat


def test_the_shared_base_sets_the_config_classes_defaults():
    # What every variant shares is what a run without a variant's base gets, and what
    # `rl --help` shows: one grid, however a config is written.
    parser = build_parser()
    defaults = flatten(yaml.safe_load(parser.dump(parser.get_defaults(), skip_none=False)))
    shared = flatten(yaml.safe_load((CONFIGS / "base" / "common.yaml").read_text()))
    assert shared and {key: defaults.get(key, "<missing>") for key in shared} == shared


@pytest.mark.parametrize("variant", sorted(json.loads(RESOLVED_BEFORE.read_text())))
def test_variant_resolves_to_its_recorded_settings(variant):
    expected = json.loads(RESOLVED_BEFORE.read_text())[variant]
    for key, (old, new) in DELIBERATE_CHANGES.items():
        assert expected[key] == old, f"{variant}: the record's {key} is not the old value"
        expected[key] = new
    now = flatten(resolved(CONFIGS / f"{variant}.yaml"))
    assert {key: now.get(key, "<missing>") for key in flatten(expected)} == flatten(expected)
    # A key added to the config classes since the record must hold its default.
    parser = build_parser()
    defaults = flatten(yaml.safe_load(parser.dump(parser.get_defaults(), skip_none=False)))
    added = {key: value for key, value in now.items() if key not in flatten(expected)}
    if variant in DREAMING_FROM_PPO_DREAMER:
        for key, value in DELIBERATE_ADDITIONS.items():
            assert added.pop(key, "<missing>") == value, f"{variant}: {key}"
    assert added == {key: defaults[key] for key in added}


def test_saved_config_is_resolved_and_loads_alone(tmp_path):
    _, dumped = parse_config(["--config", str(CONFIGS / "ppo_dreamer_input.yaml")])
    assert "base" not in yaml.safe_load(dumped)
    saved = tmp_path / "config.yaml"
    saved.write_text(dumped)
    assert resolved(saved) == resolved(CONFIGS / "ppo_dreamer_input.yaml")


def test_command_line_overrides_the_composed_file():
    values = resolved(CONFIGS / "ppo_dreamer_sparse.yaml", "--env.kwargs.goal_interval", "3")
    assert values["env"]["kwargs"] == {
        "goal_source": "diffusion",
        "goal_interval": 3,
        "reward_type": "pixel+sparse",
        "sampler_precision": 32,
    }


def test_variant_merges_mappings_and_replaces_the_rest(tmp_path):
    (tmp_path / "base.yaml").write_text(
        "variant: b\nenv:\n  tasks: [kettle, microwave]\n  kwargs: {goal_interval: 5}\n"
    )
    (tmp_path / "variant.yaml").write_text(
        "base: base.yaml\nvariant: v\nenv:\n  tasks: [microwave]\n  kwargs: {image_size: 32}\n"
    )
    values = resolved(tmp_path / "variant.yaml")
    assert values["variant"] == "v"
    assert values["env"]["tasks"] == ["microwave"]
    assert values["env"]["kwargs"] == {"goal_interval": 5, "image_size": 32}


def test_missing_base_names_the_file(tmp_path):
    variant = tmp_path / "variant.yaml"
    variant.write_text("base: base/nothere.yaml\nvariant: v\n")
    with pytest.raises(ValueError, match=r"variant\.yaml: its base .*nothere\.yaml: cannot read"):
        parse_config(["--config", str(variant)])


def test_cycle_of_bases_names_the_files(tmp_path):
    (tmp_path / "a.yaml").write_text("base: b.yaml\nvariant: a\n")
    (tmp_path / "b.yaml").write_text("base: a.yaml\nseed: 1\n")
    with pytest.raises(ValueError, match=r"b\.yaml: its base .*a\.yaml makes a cycle") as error:
        parse_config(["--config", str(tmp_path / "a.yaml")])
    assert "a.yaml -> " in str(error.value) and "b.yaml -> " in str(error.value)


@pytest.mark.parametrize("base", ["{a: 1}", "[]", "[a.yaml, 3]", "''"])
def test_base_that_is_not_a_file_name_is_rejected(tmp_path, base):
    variant = tmp_path / "variant.yaml"
    variant.write_text(f"base: {base}\nvariant: v\n")
    with pytest.raises(
        ValueError, match=r"variant\.yaml: base must be a config file name or a list of them"
    ):
        parse_config(["--config", str(variant)])


def test_a_list_of_bases_merges_in_order_under_the_variant(tmp_path):
    (tmp_path / "a.yaml").write_text(
        "seed: 1\neval: {freq: 100, episodes: 3}\n"
        "env: {tasks: [kettle], kwargs: {goal_interval: 5}}\n"
    )
    (tmp_path / "b.yaml").write_text("eval: {freq: 200}\nenv: {kwargs: {image_size: 32}}\n")
    (tmp_path / "variant.yaml").write_text(
        "base: [a.yaml, b.yaml]\nvariant: v\nseed: 5\nenv: {kwargs: {goal_interval: 3}}\n"
    )
    values = resolved(tmp_path / "variant.yaml")
    assert (values["variant"], values["seed"]) == ("v", 5)
    assert values["eval"]["freq"] == 200 and values["eval"]["episodes"] == 3  # b over a
    assert values["env"]["tasks"] == ["kettle"]
    assert values["env"]["kwargs"] == {"goal_interval": 3, "image_size": 32}  # the variant last
    (tmp_path / "variant.yaml").write_text("base: [b.yaml, a.yaml]\nvariant: v\n")
    assert resolved(tmp_path / "variant.yaml")["eval"]["freq"] == 100  # now a over b


def test_bases_that_share_a_base_are_no_cycle(tmp_path):
    (tmp_path / "common.yaml").write_text("seed: 2\n")
    (tmp_path / "x.yaml").write_text("base: common.yaml\neval: {freq: 100}\n")
    (tmp_path / "y.yaml").write_text("base: common.yaml\neval: {episodes: 4}\n")
    (tmp_path / "variant.yaml").write_text("base: [x.yaml, y.yaml]\nvariant: v\n")
    values = resolved(tmp_path / "variant.yaml")
    assert (values["seed"], values["eval"]["freq"], values["eval"]["episodes"]) == (2, 100, 4)


def test_a_missing_or_circular_base_in_a_list_names_the_file(tmp_path):
    (tmp_path / "ok.yaml").write_text("seed: 1\n")
    variant = tmp_path / "variant.yaml"
    variant.write_text("base: [ok.yaml, nothere.yaml]\nvariant: v\n")
    with pytest.raises(ValueError, match=r"variant\.yaml: its base .*nothere\.yaml: cannot read"):
        parse_config(["--config", str(variant)])
    (tmp_path / "a.yaml").write_text("base: [ok.yaml, variant.yaml]\nseed: 1\n")
    variant.write_text("base: [a.yaml]\nvariant: v\n")
    with pytest.raises(ValueError, match=r"a\.yaml: its base .*variant\.yaml makes a cycle"):
        parse_config(["--config", str(variant)])


@pytest.mark.parametrize("variant", sorted(path.stem for path in CONFIGS.glob("*_four_tasks.yaml")))
def test_a_four_task_variant_is_its_kettle_variant_with_the_overlay(variant):
    """The four-task switch lives in one overlay: each *_four_tasks variant differs from
    its kettle variant in the overlay's keys and its name, nothing else."""
    kettle = variant.removesuffix("_four_tasks")
    four = flatten(resolved(CONFIGS / f"{variant}.yaml"))
    expected = flatten(resolved(CONFIGS / f"{kettle}.yaml"))
    assert {key: expected[key] for key in FOUR_TASKS} != FOUR_TASKS  # the kettle's own
    expected.update({"variant": variant, **FOUR_TASKS})
    assert four == expected


def test_an_overlay_is_no_variant(tmp_path, capsys):
    """An overlay (or any config file) that names no variant is refused: its runs would
    have no name of their own."""
    with pytest.raises(ValueError, match=r"variant: the config names no variant"):
        parse_config(["--config", str(OVERLAYS / "four_tasks.yaml")])
    alone = tmp_path / "alone.yaml"
    alone.write_text("env: {id: FrankaKitchen-v1}\n")
    assert rl_main(["--config", str(alone), "--output_dir", str(tmp_path / "run")]) == 2
    assert "error: variant: the config names no variant" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("argv", [["--print_config"], [], ["--seed", "3"]])
def test_rl_without_a_config_is_refused_naming_it(argv, tmp_path, capsys, monkeypatch):
    """A bare ``rl`` used to print (and train) the dataclass defaults as ``variant:
    ppo_state`` on DreamerKitchen-v0: a dreaming agent under the state baseline's name.
    Now it names the option it needs, prints no config and trains nothing."""
    monkeypatch.chdir(tmp_path)  # a run on the defaults would land in ./runs/
    assert cli_main(["rl", *argv]) == 2
    out, err = capsys.readouterr()
    assert out == "" and "variant:" not in err
    assert err.startswith("error: no --config: ") and "--config configs/rl/<variant>.yaml" in err
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="no --config"):
        parse_config(argv)


def test_variant_with_a_base_names_its_own_variant(tmp_path):
    # Else its runs would go to runs/ppo_dreamer/, and resume ppo_dreamer's.
    variant = tmp_path / "variant.yaml"
    variant.write_text(f"base: {CONFIGS / 'ppo_dreamer.yaml'}\nseed: 3\n")
    with pytest.raises(ValueError, match=r"variant\.yaml: a config that names a base must name"):
        parse_config(["--config", str(variant)])
    with pytest.raises(ValueError, match=r"ppo\.yaml: a config that names a base must name"):
        parse_config(["--config", str(CONFIGS / "base" / "ppo.yaml")])


def test_unknown_key_in_a_base_names_the_base(tmp_path):
    (tmp_path / "base.yaml").write_text("ppo:\n  n_step: 64\n")
    (tmp_path / "variant.yaml").write_text("base: base.yaml\nvariant: v\n")
    with pytest.raises(ValueError, match=r"base\.yaml: .*n_step"):
        parse_config(["--config", str(tmp_path / "variant.yaml")])


@pytest.mark.parametrize("preset", sorted(json.loads(PRINTED_BEFORE.read_text())))
def test_diffusion_preset_prints_its_recorded_settings(preset, capsys):
    record = json.loads(PRINTED_BEFORE.read_text())[preset]
    argv = ["fit"]
    for config in record["configs"]:
        argv += ["--config", str(DIFFUSION_CONFIGS / config)]
    with pytest.raises(SystemExit) as exit_info:
        diffusion_cli([*argv, "--print_config"])
    assert exit_info.value.code in (0, None)
    printed = flatten(yaml.safe_load(capsys.readouterr().out))
    expected = record["settings"]
    assert {key: printed.get(key, "<missing>") for key in expected} == expected


def test_code_versions_read_a_variant_over_its_bases(tmp_path):
    """src/study/code_versions.py compares a variant's learning settings between commits: a
    change in its base is a change of the variant."""
    import subprocess

    from src.study import code_versions as module

    def commit(files: dict[str, str]) -> str:
        for name, text in files.items():
            (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
            (tmp_path / name).write_text(text)
        git = ["git", "-C", str(tmp_path), "-c", "user.name=t", "-c", "user.email=t@t"]
        subprocess.run([*git, "init", "-q"], check=True)
        subprocess.run([*git, "add", "-A"], check=True)
        subprocess.run([*git, "commit", "-q", "-m", "c"], check=True)
        return subprocess.run([*git, "rev-parse", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()  # fmt: skip

    first = commit({
        "configs/rl/base/ppo.yaml": "algo: ppo\nppo:\n  gamma: 0.99\n  n_steps: 64\n",
        "configs/rl/v.yaml": "base: base/ppo.yaml\nvariant: v\nppo:\n  n_steps: 32\n",
    })  # fmt: skip
    second = commit({"configs/rl/base/ppo.yaml": "algo: ppo\nppo:\n  gamma: 0.9\n  n_steps: 64\n"})
    git = module.Git(tmp_path)
    configs = [module.variant_config(git, c, "configs/rl/v.yaml", {}) for c in (first, second)]
    assert [config["ppo"] for config in configs] == [
        {"gamma": 0.99, "n_steps": 32},
        {"gamma": 0.9, "n_steps": 32},
    ]
    assert configs[0]["algo"] == "ppo" and "base" not in configs[0]


@pytest.mark.parametrize("study", ["figure4", "shaping", "four_tasks"])
def test_the_finished_studies_sweeps_dream_with_the_model_their_runs_dreamed_with(
    study, monkeypatch
):
    """Their runs dreamed with subgoal_cpu (each PLAN.md or README), the env's default
    until it became subgoal_patch2_distill: a rerun of their sweep must dream with it too,
    so every trial that imagines pins it; the others load no model."""
    from src.diffusion.predictor import TEACHER_MODEL_NAME
    from src.rl.records.fingerprint import model_files

    monkeypatch.chdir(REPO)  # the variants' paths in a sweep are relative to the checkout
    config, _, _ = sweep.parse(["--config", str(REPO / "configs" / "sweeps" / f"{study}.yaml")])
    dreaming = 0
    for spec in config.variants:
        argv, _ = sweep.trial_options(config, spec, spec.seeds[0])
        files = model_files(parse_config(argv)[0])
        if files:
            dreaming += 1
            assert files[0].name == TEACHER_MODEL_NAME, spec.config
    assert dreaming > 0
