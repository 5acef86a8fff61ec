"""Bad inputs and faults a user can run into: each gets a clear answer (issue 13)."""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import zipfile
from pathlib import Path

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest
import torch
import yaml
from stable_baselines3.common.save_util import json_to_data
from test_rl import CONFIGS, TINY, TINY_ALGO
from test_sweep import _config as sweep_config

import src.envs  # noqa: F401  (registers DreamerKitchen-v0)
from src.cli import BENCHMARKS, COMMANDS
from src.cli import main as cli_main
from src.diffusion.predictor import SubgoalPredictor
from src.kitchen.collect import CollectConfig, collect_dataset
from src.rl import train
from src.rl.runs.lock import RUN_LOCK
from src.rl.train import main as rl_main
from src.study import sweep
from src.utils.errors import DEBUG_ENV

REPO = Path(__file__).resolve().parents[1]
TINY_DIFFUSION = str(REPO / "configs" / "diffusion" / "tiny.yaml")


def _state_run(algo: str) -> list[str]:
    return ["--config", str(CONFIGS / f"{algo}_state.yaml"), *TINY, *TINY_ALGO[algo]]


STATE_RUN = _state_run("ppo")


def _exit_code(argv: list[str]) -> int:
    """``python -m src.cli`` status; argparse-style parsers exit instead of returning."""
    try:
        return cli_main(argv)
    except SystemExit as exit_info:
        return exit_info.code


@pytest.mark.parametrize(
    "algo,option,message",
    [
        ("ppo", ["--ppo.learning_rate", "-1"], "ppo.learning_rate must be > 0, got -1.0"),
        ("ppo", ["--ppo.batch_size", "1"], "ppo.batch_size must be ≥ 2, got 1"),
        ("ppo", ["--ppo.gamma", "1.5"], "ppo.gamma must be in (0, 1], got 1.5"),
        ("sac", ["--sac.tau", "0"], "sac.tau must be in (0, 1], got 0.0"),
        ("sac", ["--sac.gradient_steps", "0"], "sac.gradient_steps must be ≥ 1 or -1, got 0"),
    ],
)
def test_rl_refuses_hyperparameters_out_of_range_before_building_anything(
    algo, option, message, tmp_path, capsys
):
    run_dir = tmp_path / "run"
    argv = ["rl", *_state_run(algo), "--output_dir", str(run_dir), *option]
    assert cli_main(argv) == 2
    err = capsys.readouterr().err
    assert f"error: {message}" in err and "Traceback" not in err
    assert not run_dir.exists()


# -- resume that finds nothing ---------------------------------------------------------


def test_rl_refuses_a_run_alike_on_the_command_line_and_in_a_sweep_trial(tmp_path, capsys):
    """A sweep's Ray trial calls src.rl.train.main with its output in the trial's log:
    a refused run gives it the status and the lines `python -m src.cli rl` gives."""
    argv = [*STATE_RUN, "--output_dir", str(tmp_path / "typo"), "--resume", "true"]
    assert cli_main(["rl", *argv]) == 2
    from_cli = capsys.readouterr()
    assert rl_main(argv) == 2
    from_trial = capsys.readouterr()
    assert (from_trial.out, from_trial.err) == (from_cli.out, from_cli.err)
    lines = from_cli.err.splitlines()
    assert lines[0].startswith("error: --resume true, but ") and len(lines) == 2
    assert f"{DEBUG_ENV}=1" in lines[1] and "Traceback" not in from_cli.err


def test_rl_resume_true_without_a_checkpoint_names_the_directory(tmp_path, capsys):
    run_dir = tmp_path / "typo"
    assert rl_main([*STATE_RUN, "--output_dir", str(run_dir), "--resume", "true"]) == 2
    err = capsys.readouterr().err
    assert str(run_dir) in err and "--resume auto" in err
    assert not run_dir.exists()  # a refused run writes nothing
    # "Resume if present", asked for explicitly: a new run, then a resumed one.
    assert rl_main([*STATE_RUN, "--output_dir", str(run_dir), "--resume", "auto"]) == 0
    longer = [*STATE_RUN, "--output_dir", str(run_dir), "--total_timesteps", "48"]
    assert rl_main([*longer, "--resume", "auto"]) == 0
    assert "resuming" in capsys.readouterr().out
    assert json.loads((run_dir / "checkpoints" / "latest.json").read_text())["step"] == 48


def test_sweep_resumes_only_the_runs_it_found(tmp_path):
    directory = tmp_path / "runs" / "ppo_state" / "seed1" / "checkpoints"
    directory.mkdir(parents=True)
    (directory / "latest.json").write_text(json.dumps({"step": 16, "model": "m.zip"}))
    resume = {
        t.seed: t.argv[t.argv.index("--resume") + 1] for t in sweep.plan(sweep_config(tmp_path))
    }
    assert resume == {0: "false", 1: "true"}


@pytest.fixture
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_fit_ckpt_path_last_without_a_checkpoint_names_the_directory(
    tmp_path, monkeypatch, capsys, one_thread
):
    monkeypatch.chdir(tmp_path)
    args = ["fit", "--config", TINY_DIFFUSION, "--data", "test_diffusion.MovingSquaresDataModule"]
    assert cli_main([*args, "--ckpt_path", "last"]) == 2
    err = capsys.readouterr().err
    assert "runs/diffusion/tiny/checkpoints" in err and "--allow_missing_ckpt" in err
    assert not Path("runs/diffusion/tiny/checkpoints").exists()
    last = ["--ckpt_path", "last", "--allow_missing_ckpt", "true", "--trainer.max_steps", "4"]
    assert cli_main([*args, *last]) == 0
    assert Path("runs/diffusion/tiny/checkpoints/last.ckpt").is_file()


# -- resuming runs no code from the run directory --------------------------------------


class _WritesMarker:
    """Unpickling this writes a file: what a crafted checkpoint could do instead."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return exec, (f"open({str(self.marker)!r}, 'w').write('ran')",)


def _craft(zip_path: Path, marker: Path) -> None:
    """Make every cloudpickled entry of an SB3 zip's ``data``, and one more, run code."""
    payload = {":serialized:": base64.b64encode(cloudpickle.dumps(_WritesMarker(marker))).decode()}
    with zipfile.ZipFile(zip_path) as archive:
        entries = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(entries["data"])
    serialized = [
        key for key, value in data.items() if isinstance(value, dict) and ":serialized:" in value
    ]
    assert "lr_schedule" in serialized
    crafted = {**data, **{key: payload for key in serialized}, "crafted": payload}
    entries["data"] = json.dumps(crafted).encode()
    with zipfile.ZipFile(zip_path, "w") as archive:
        for name, content in entries.items():
            archive.writestr(name, content)
    # The payload is live: SB3's own reader (what PPO.load calls) runs it.
    json_to_data(entries["data"].decode())
    assert marker.read_text() == "ran"
    marker.unlink()


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_resume_runs_no_code_from_a_crafted_model_zip(algo, tmp_path, capsys):
    run_dir = tmp_path / "run"
    args = [*_state_run(algo), "--output_dir", str(run_dir)]
    assert rl_main(args) == 0
    marker = tmp_path / "marker"
    _craft(run_dir / "checkpoints" / "model_000000032.zip", marker)
    assert rl_main([*args, "--total_timesteps", "48", "--resume", "true"]) == 0
    assert not marker.exists()
    assert "resuming" in capsys.readouterr().out
    assert json.loads((run_dir / "checkpoints" / "latest.json").read_text())["step"] == 48


def test_resume_refuses_other_hyperparameters(tmp_path, capsys):
    run_dir = tmp_path / "run"
    args = [*STATE_RUN, "--output_dir", str(run_dir)]
    assert rl_main(args) == 0
    config = (run_dir / "config.yaml").read_text()
    other = [*args, "--total_timesteps", "48", "--ppo.ent_coef", "0.5", "--resume", "true"]
    assert rl_main(other) == 2
    assert "ppo.ent_coef 0.01 in the checkpoint, 0.5 in the config" in capsys.readouterr().err
    assert (run_dir / "config.yaml").read_text() == config  # the run keeps its own
    # The precision of the first layers is part of how the run trained, too.
    other = [*args, "--total_timesteps", "48", "--policy.first_layer_dtype", "bfloat16"]
    assert rl_main([*other, "--resume", "true"]) == 2
    err = capsys.readouterr().err
    assert "policy.first_layer_dtype 'float32' in the checkpoint, 'bfloat16' in the config" in err
    assert (run_dir / "config.yaml").read_text() == config


def _files(run_dir: Path) -> dict[str, bytes]:
    """The run's files by name, less rl.lock: who took the directory last, which every
    start writes, not a record of the run."""
    return {
        path.relative_to(run_dir).as_posix(): path.read_bytes()
        for path in sorted(run_dir.rglob("*"))
        if path.is_file() and path.name != RUN_LOCK
    }


def test_a_refused_resume_changes_none_of_the_runs_files(tmp_path, capsys):
    """Every check that can refuse a resume comes before the run's records are written:
    its config.yaml, commits.txt and fingerprint.json (and every other file) stay as
    they were, and no TensorBoard file is added."""
    run_dir = tmp_path / "run"
    args = [*STATE_RUN, "--output_dir", str(run_dir)]
    assert rl_main(args) == 0
    resume = [*args, "--total_timesteps", "48", "--resume", "true"]
    refusals = [
        # Found by the model's check (hyperparameters), by the run state's (its envs),
        # by the fingerprint's (its file: not JSON, or JSON of another shape).
        (["--ppo.learning_rate", "0.001"], "ppo.learning_rate 0.0003 in the checkpoint", None),
        (["--env.n_envs", "2"], "saved with another env.n_envs", None),
        # The seed leaves the fingerprint, so the run's config.yaml holds it to its own.
        (["--seed", "7"], "trained with seed 0, not 7: resume it with --seed 0", None),
        ([], "fingerprint.json is not a readable run fingerprint", "{not json"),
        ([], "fingerprint.json is not a readable run fingerprint", "[]"),
    ]
    for extra, message, fingerprint_text in refusals:
        if fingerprint_text is not None:
            (run_dir / "fingerprint.json").write_text(fingerprint_text)
        before = _files(run_dir)
        assert {"config.yaml", "commits.txt", "fingerprint.json"} <= before.keys()
        capsys.readouterr()
        assert rl_main([*resume, *extra]) == 2, message
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err
        assert _files(run_dir) == before, message


def test_a_resume_with_nothing_to_train_writes_nothing(tmp_path, capsys):
    run_dir = tmp_path / "run"
    args = [*STATE_RUN, "--output_dir", str(run_dir)]
    assert rl_main(args) == 0
    before = _files(run_dir)
    step = yaml.safe_load((run_dir / "config.yaml").read_text())["total_timesteps"]
    for budget in (step, 8):  # its own budget again, or one it has passed
        capsys.readouterr()
        assert rl_main([*args, "--total_timesteps", str(budget), "--resume", "true"]) == 0
        assert "nothing to train, and the run's records are left as they are" in (
            capsys.readouterr().out
        )
        assert _files(run_dir) == before  # config.yaml keeps the run's own budget


def test_a_run_directory_that_another_process_trains_in_is_refused(
    tmp_path, capsys, hold_elsewhere
):
    """Two processes training into one directory would interleave their evaluation rows
    and replace each other's checkpoints: the second is refused before it builds its envs
    and writes nothing; once the first is gone (SIGKILL: the kernel drops its lock), the
    run resumes."""
    run_dir = tmp_path / "run"
    args = [*STATE_RUN, "--output_dir", str(run_dir)]
    assert rl_main(args) == 0
    holder = hold_elsewhere(run_dir)
    before = {**_files(run_dir), RUN_LOCK: (run_dir / RUN_LOCK).read_bytes()}
    resume = [*args, "--total_timesteps", "48", "--resume", "true"]
    capsys.readouterr()
    assert rl_main(resume) == 2
    err = capsys.readouterr().err
    assert f"error: {run_dir} is in use: another rl process trains there" in err
    assert f"(pid {holder.pid} on host {socket.gethostname()}, since " in err
    assert "continue the run with --resume true" in err and "Traceback" not in err
    assert {**_files(run_dir), RUN_LOCK: (run_dir / RUN_LOCK).read_bytes()} == before
    # A run being started (no checkpoint yet) is guarded as well.
    starting = tmp_path / "starting"
    starting.mkdir()
    hold_elsewhere(starting)
    assert rl_main([*STATE_RUN, "--output_dir", str(starting)]) == 2
    assert f"{starting} is in use" in capsys.readouterr().err
    assert [path.name for path in starting.iterdir()] == [RUN_LOCK]

    holder.kill()
    holder.wait()
    assert rl_main(resume) == 0
    assert json.loads((run_dir / "checkpoints" / "latest.json").read_text())["step"] == 48


def test_a_run_that_another_process_saved_into_while_it_started_is_refused(
    tmp_path, capsys, monkeypatch
):
    """The lock is taken once the envs are built; a run that another process saved into
    the directory meanwhile is not overwritten by a new one."""
    other, run_dir = tmp_path / "other", tmp_path / "run"
    assert rl_main([*STATE_RUN, "--output_dir", str(other)]) == 0
    build = train.make_env

    def make_env(config, *args, evaluation, **kwargs):
        if evaluation:  # the other process's run lands while this one starts
            shutil.copytree(other, run_dir)
        return build(config, *args, evaluation=evaluation, **kwargs)

    monkeypatch.setattr(train, "make_env", make_env)
    capsys.readouterr()
    assert rl_main([*STATE_RUN, "--output_dir", str(run_dir)]) == 2
    err = capsys.readouterr().err
    assert f"{run_dir} changed while this run was starting" in err and "Traceback" not in err
    assert _files(run_dir) == _files(other)


@pytest.mark.parametrize("native", [True, False])
def test_auto_first_layers_follow_the_cpu_and_resume_checks_the_choice(
    native, tmp_path, capsys, monkeypatch
):
    # A run that chose bfloat16 on a CPU with AMX and is resumed with "auto" on one without
    # would go on in float32: refused, naming what "auto" chose.
    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: native)
    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: False)
    chosen, other = ("bfloat16", "float32") if native else ("float32", "bfloat16")
    run_dir = tmp_path / "run"
    args = [*STATE_RUN, "--output_dir", str(run_dir), "--policy.first_layer_dtype"]
    assert rl_main([*args, "auto"]) == 0
    assert f"first layers: {chosen}" in capsys.readouterr().out
    saved = json.loads((run_dir / "checkpoints" / "latest.json").read_text())
    resume = ["--total_timesteps", "48", "--resume", "true"]
    assert rl_main([*args, other, *resume]) == 2
    err = capsys.readouterr().err
    assert f"{chosen!r} in the checkpoint, {other!r} in the config" in err
    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: not native)
    assert rl_main([*args, "auto", *resume]) == 2
    err = capsys.readouterr().err
    assert f"{chosen!r} in the checkpoint, {other!r} in the config ('auto' on this cpu)" in err
    assert json.loads((run_dir / "checkpoints" / "latest.json").read_text()) == saved
    assert rl_main([*args, chosen, *resume]) == 0  # its own choice, named, resumes it


# -- a damaged RL checkpoint -----------------------------------------------------------


def test_damaged_rl_checkpoint_names_the_file_and_the_way_back(tmp_path, capsys):
    run_dir = tmp_path / "run"
    args = [*STATE_RUN, "--output_dir", str(run_dir)]
    assert rl_main(args) == 0
    directory = run_dir / "checkpoints"
    assert json.loads((directory / "previous.json").read_text())["step"] == 16
    resume = [*args, "--total_timesteps", "48", "--resume", "true"]
    for name in ("normalization_000000032.npz", "model_000000032.zip", "latest.json"):
        path = directory / name
        intact = path.read_bytes()
        path.write_bytes(intact[: len(intact) // 2])
        assert rl_main(resume) == 2
        err = capsys.readouterr().err
        assert str(path) in err and "damaged" in err, name
        assert "previous checkpoint (step 16)" in err and str(directory / "previous.json") in err
        path.write_bytes(intact)
    pointer = directory / "latest.json"
    intact = pointer.read_text()
    pointer.write_text(json.dumps({**json.loads(intact), "episodes": {"infos": "?"}}))
    assert rl_main(resume) == 2
    err = capsys.readouterr().err
    assert str(pointer) in err and "damaged" in err and "episode window" in err
    pointer.write_text(intact)
    (directory / "model_000000032.zip").write_bytes(b"")
    # The way back the message gives.
    shutil.copy(directory / "previous.json", directory / "latest.json")
    assert rl_main(resume) == 0
    assert "from step 16" in capsys.readouterr().out
    assert json.loads((directory / "latest.json").read_text())["step"] == 48


# -- a model file and its config -------------------------------------------------------


def _export(tmp_path: Path) -> Path:
    from conftest import untrained_predictor

    predictor = untrained_predictor(32, steps=1)
    predictor.data_config = {"image_size": 32}
    return predictor.save_weights(tmp_path / "model.safetensors")


def _edit_config(path: Path, net=None, data=None) -> Path:
    config_path = path.with_suffix(".json")
    meta = json.loads(config_path.read_text())
    meta["net"].update(net or {})
    meta["data"].update(data or {})
    config_path.write_text(json.dumps(meta))
    return config_path


@pytest.mark.parametrize(
    "damage,named,message",
    [
        ("image_size", "json", "data.image_size is 64"),
        ("channels", "safetensors", "conv_in.weight (16, 2, 3, 3) where the config makes (16, 6"),
        ("bad_size", "json", "must be divisible"),
        ("truncated_json", "json", "is not valid JSON"),
        ("truncated_weights", "safetensors", "not a readable safetensors file"),
    ],
)
def test_an_export_and_its_config_are_checked_together(tmp_path, damage, named, message):
    path = _export(tmp_path)
    config_path = path.with_suffix(".json")
    if damage == "image_size":
        _edit_config(path, data={"image_size": 64})
    elif damage == "channels":
        _edit_config(path, net={"image_channels": 3})
    elif damage == "bad_size":
        _edit_config(path, net={"sample_size": 31}, data={"image_size": 31})
    else:
        damaged = config_path if damage == "truncated_json" else path
        damaged.write_bytes(damaged.read_bytes()[:-20])
    with pytest.raises(ValueError, match=re.escape(message)) as error:
        SubgoalPredictor.from_checkpoint(path, device="cpu")
    assert str(error.value).startswith(str(config_path if named == "json" else path))


@pytest.mark.parametrize(
    "content", [np.random.default_rng(0).bytes(4096), b"junk\n", b"{}", b"\x80\x02K"]
)
def test_a_ckpt_of_other_bytes_gets_no_advice_to_unpickle(tmp_path, content):
    path = tmp_path / "model.ckpt"
    path.write_bytes(content)
    with pytest.raises(ValueError, match="not a subgoal-model checkpoint") as error:
        SubgoalPredictor.from_checkpoint(path, device="cpu")
    assert str(path) in str(error.value) and "weights_only" not in str(error.value)


# -- collect killed mid-run ------------------------------------------------------------


def test_collect_removes_staging_dirs_of_dead_runs_only(tmp_path, monkeypatch):
    root = tmp_path / "datasets"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    host = socket.gethostname()
    stale = root / f".collect-{host}-{int(dead.stdout)}-abc123"
    live = root / f".collect-{host}-{os.getpid()}-def456"
    elsewhere = root / f".collect-some-other-host-{int(dead.stdout)}-ghi789"
    for directory in (stale, live, elsewhere):
        (directory / "dreamer").mkdir(parents=True)
    config = CollectConfig(
        dataset_id="dreamer/kitchen-test-v0",
        tasks=["kettle"],
        episodes=1,
        max_steps=80,
        progress=False,
    )
    with pytest.warns(UserWarning, match="left behind by a collect run that was killed"):
        collect_dataset(config)
    assert not stale.exists() and live.exists() and elsewhere.exists()
    assert sorted(p.name for p in root.iterdir()) == sorted(["dreamer", live.name, elsewhere.name])


# -- bad actions and frames ------------------------------------------------------------


def test_env_step_refuses_nan_and_wrong_length_actions():
    env = gym.make("DreamerKitchen-v0", goal_source="none", reward_type="sparse")
    env.reset(seed=0)
    size = env.action_space.shape[0]
    with pytest.raises(
        ValueError, match=rf"action must have shape \({size},\).*got \({size - 1},\)"
    ):
        env.step(np.zeros(size - 1, np.float32))
    action = np.zeros(size, np.float32)
    action[2] = np.nan
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(action)
    env.step(np.zeros(size, np.float32))  # the env is still usable
    env.close()


def test_predict_refuses_nan_frames(tiny_predictor):
    frames = torch.zeros(2, 1, 32, 32)
    frames[1, 0, 3, 4] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        tiny_predictor.predict(frames)


# -- CLI errors ------------------------------------------------------------------------


def test_cli_prints_errors_raised_on_purpose_without_a_traceback(
    minari_store, monkeypatch, capsys, tmp_path
):
    missing_model = "/nonexistent/model.safetensors"
    cases = {
        "k must be": ["pairs", "--pairs.k", "0"],
        "not in the local Minari store": ["pairs", "--pairs.dataset_id", "nope/none-v0"],
        missing_model: [
            "rl",
            "--config",
            str(CONFIGS / "ppo_dreamer.yaml"),
            "--env.kwargs.checkpoint",
            missing_model,
            "--output_dir",  # not the repository's runs/, which may hold a real run
            str(tmp_path / "run"),
        ],
        # Refused before the quickstart records or renders anything.
        "--checkpoint sets the subgoal model of --agent expert": [
            "quickstart",
            "--checkpoint",
            missing_model,
        ],
        "--policy /nonexistent/policy.zip: no such run directory": [
            "quickstart",
            "--policy",
            "/nonexistent/policy.zip",
        ],
        "--policy /nonexistent: no such run directory": ["evaluate", "--policy", "/nonexistent"],
    }
    for message, argv in cases.items():
        assert cli_main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and message in err and "Traceback" not in err, argv
    with pytest.raises(ValueError, match="k must be"):
        cli_main(["--debug", "pairs", "--pairs.k", "0"])
    monkeypatch.setenv(DEBUG_ENV, "1")
    with pytest.raises(ValueError, match="k must be"):
        cli_main(["pairs", "--pairs.k", "0"])


@pytest.mark.parametrize(
    "argv",
    [[name] for name in COMMANDS] + [["bench", name] for name in BENCHMARKS],
    ids=" ".join,
)
def test_every_help_names_its_options_types_in_words(argv, capsys):
    # jsonargparse prints "type: <function <locals>.<lambda> at 0x...>" for an option
    # given both type= and choices=; the choices alone are what a user needs to read.
    with pytest.raises(SystemExit) as exit_:
        cli_main([*argv, "--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: ") and "<function" not in out and " at 0x" not in out


def test_a_machine_without_opengl_is_an_error_the_user_can_fix():
    """The CLI's mapping (src/utils/errors.py) sits below src/kitchen/, so it names no
    GL error of its own: GLUnavailableError is one of its errors by its base class."""
    from src.kitchen.gl import gl_error
    from src.utils.errors import USER_ERRORS

    error = gl_error(OSError("no EGL display"))
    assert isinstance(error, USER_ERRORS) and isinstance(error, RuntimeError)
    assert "OSError: no EGL display" in str(error)


def test_cli_keeps_the_traceback_of_a_library_error(monkeypatch):
    from src import cli

    # ipaddress raises a ValueError of its own on a bad address: not one of ours.
    monkeypatch.setitem(cli.COMMANDS, "address", ("ipaddress", "ip_address", ""))
    with pytest.raises(ValueError, match="does not appear to be an IPv4 or IPv6 address"):
        cli_main(["address", "nowhere"])


@pytest.mark.parametrize(
    "model",
    [
        {"bogus_key": 3},
        {"class_path": "src.encoder.module.FrameEncoder", "init_args": {"bogus_key": 3}},
    ],
    ids=["subgoal_model", "encoder"],
)
def test_fit_with_an_unknown_option_is_one_error_not_the_usage(model, tmp_path, capsys):
    config = tmp_path / "fit.yaml"
    config.write_text(yaml.safe_dump({"model": model}))
    assert _exit_code(["fit", "--config", str(config)]) == 2
    err = capsys.readouterr().err
    assert "bogus_key" in err and "python -m src.cli fit --help" in err
    # Before: about 70 lines of usage and a tip naming cli.py.
    assert "usage:" not in err and "cli.py" not in err
    assert len(err.splitlines()) < 15


@pytest.mark.parametrize("command", ["rl", "collect", "sweep", "fit"])
def test_malformed_yaml_names_the_file(command, tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("seed: [1\n  oops: : x\n")
    assert _exit_code([command, "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert 'in "bad.yaml", line 1' in err and "<unicode string>" not in err


@pytest.mark.parametrize("command", ["rl", "sweep", "collect", "fit"])
def test_a_config_file_that_is_a_list_says_so_with_its_name(command, tmp_path, capsys):
    listed = tmp_path / "listed.yaml"
    listed.write_text("- just\n- a list\n")
    assert _exit_code([command, "--config", str(listed)]) == 2
    err = capsys.readouterr().err
    assert "listed.yaml: a config file must be a mapping of keys, got a list" in err
    assert "Unexpected config" not in err and "Traceback" not in err


def test_an_eval_env_that_cannot_be_built_is_an_error_and_closes_the_train_env(
    tmp_path, monkeypatch, capsys
):
    """The eval env is built with the training env's checks: a ValueError there (e.g. a
    subgoal model that does not fit it) is exit 2 with the message, the training env
    (its worker processes) is closed once, and no run directory is written."""
    from src.rl import train

    closed, real_make_env = [], train.make_env
    # Statistics that cannot be read: the project's own ValueError, raised while the
    # eval env is built (a test's own raise would be a traceback: not the project's).
    damaged = tmp_path / "normalization.npz"
    damaged.write_bytes(b"not an npz")

    def make_env(config, n_envs, seed, evaluation, **kwargs):
        if evaluation:
            kwargs["normalization_path"] = damaged
        venv = real_make_env(config, n_envs, seed, evaluation, **kwargs)
        real_close = venv.close
        venv.close = lambda: (closed.append(venv), real_close())
        return venv

    monkeypatch.setattr(train, "make_env", make_env)
    run_dir = tmp_path / "run"
    assert rl_main([*STATE_RUN, "--output_dir", str(run_dir)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {damaged}") and "Traceback" not in err
    assert len(closed) == 1
    assert not run_dir.exists()


def test_evaluate_and_quickstart_refuse_bad_outputs_before_playing(tmp_path, capsys):
    from src.rl.evaluate import evaluate_policy

    # Checked before the policy is even looked for, so nothing plays first.
    with pytest.raises(ValueError, match="--gif .*: name a .gif file to write \\(a folder\\)"):
        evaluate_policy(tmp_path / "no_policy", 1, 0, gif=tmp_path)
    with pytest.raises(ValueError, match="\\(not a .gif\\)"):
        evaluate_policy(tmp_path / "no_policy", 1, 0, gif=tmp_path / "out.txt")
    with pytest.raises(ValueError, match="--gif_episodes must be in \\[1, --episodes 1\\]"):
        evaluate_policy(tmp_path / "no_policy", 1, 0, gif=tmp_path / "out.gif", gif_episodes=5)
    out = tmp_path / "quickstart"
    argv = ["quickstart", "--agent", "expert", "--rollout_steps", "-5", "--out", str(out)]
    assert cli_main(argv) == 2
    assert "--rollout_steps must be ≥ 1, got -5" in capsys.readouterr().err
    assert not out.exists()


def test_bench_help_lists_the_benchmarks(capsys):
    assert cli_main(["bench", "--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: python -m src.cli bench <benchmark>")
    assert all(f"\n  {name} " in out for name in BENCHMARKS)
    assert cli_main(["bench"]) == 2
    assert "bench needs one of" in capsys.readouterr().err


@pytest.mark.parametrize(
    "options,message",
    [
        (["--n_steps", "0"], "--n_steps 0: at least 1"),
        (["--rollouts", "1"], "--rollouts 1: at least 2"),
        (["--eval_episodes", "0"], "--eval_episodes 0: at least 1"),
        # ppo_dreamer's options, with no ppo_dreamer row to shape: before, ignored unsaid.
        (
            ["--variants", "ppo_dreamer_latent", "--checkpoint", "missing.ckpt"],
            "--checkpoint shape ppo_dreamer's rows only, and --variants has no ppo_dreamer",
        ),
        (
            ["--variants", "ppo_dreamer", "--checkpoint", "missing.ckpt"],
            "missing.ckpt: no such file",
        ),
    ],
)
def test_bench_train_refuses_its_own_bad_options_before_any_run(options, message, tmp_path, capsys):
    assert cli_main(["bench", "train", *options]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and "total_timesteps" not in err


@pytest.mark.parametrize("command", ["export", "export_encoder"])
def test_an_export_refuses_a_taken_or_unwritable_out_before_reading_anything(
    command, tmp_path, capsys
):
    # No checkpoint at all: the --out check comes first, so a bad path costs nothing.
    missing = ["--checkpoint", str(tmp_path / "missing.ckpt")]
    taken = tmp_path / "model.safetensors"
    taken.write_text("a shipped model")
    (tmp_path / "folder.safetensors").mkdir()
    (tmp_path / "file").write_text("x")
    cases = {
        "exists; pass --overwrite to replace it": taken,
        "that is a directory": tmp_path / "folder.safetensors",
        "file is a file, not a folder": tmp_path / "file" / "model.safetensors",
    }
    for message, out in cases.items():
        assert _exit_code([command, *missing, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: --out ") and message in err and "Traceback" not in err
    assert taken.read_text() == "a shipped model"
    # --overwrite lets it past the out check, to the missing checkpoint.
    assert _exit_code([command, *missing, "--out", str(taken), "--overwrite"]) == 2
    assert "missing.ckpt" in capsys.readouterr().err
    # An empty --checkpoint is the current folder to a Path: it is named as a folder.
    assert (
        _exit_code([command, "--checkpoint", "", "--out", str(tmp_path / "new.safetensors")]) == 2
    )
    err = capsys.readouterr().err
    assert "that is a folder (an empty path is the current folder)" in err, err


@pytest.mark.parametrize(
    "argv,message",
    [
        (["dreams", "--out", "gallery.jpg"], "--out gallery.jpg: the gallery is a PNG"),
        (["dreams", "--cache_dir", "file"], "--cache_dir file: file is a file, not a folder"),
        (["dreams", "--guidance_scale", "nan"], "--guidance_scale must be a finite number"),
        (["dreams", "--sequence", "kettle", "--max_steps", "0"], "--max_steps must be ≥ 1"),
        # An option the chosen gallery ignores is an error, not a no-op.
        (["dreams", "--columns", "3"], "--columns applies only to --sequence"),
        (
            ["dreams", "--sequence", "kettle", "--chain", "2"],
            "--chain applies only to the per-task",
        ),
        (["pairs", "--preview", "preview.txt"], "--preview preview.txt: the preview is a PNG"),
        (["pairs", "--preview", "folder/x.png"], "folder/x.png: that is a directory"),
        (["pairs", "--preview_pairs", "2"], "--preview_pairs sizes the preview: give --preview"),
        (["pairs", "--preview", "p.png", "--preview_pairs", "0"], "--preview_pairs must be ≥ 1"),
        (["pairs", "--cache_dir", "file/deeper"], "--cache_dir file/deeper: file is a file"),
    ],
)
def test_dreams_and_pairs_check_their_options_before_any_work(
    argv, message, tmp_path, monkeypatch, capsys
):
    monkeypatch.chdir(tmp_path)
    Path("file").write_text("x")
    Path("folder/x.png").mkdir(parents=True)
    # A dataset that does not exist: each check comes before the data is looked for.
    assert (
        _exit_code([*argv, *(["--pairs.dataset_id", "none/none-v0"] if argv[0] == "pairs" else [])])
        == 2
    )
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


@pytest.mark.parametrize(
    "argv,message",
    [
        (["collect", "--dataset_id", "not_an_id"], "'not_an_id' is not a Minari dataset id"),
        (["collect", "--tasks", "[kettle,kettle]"], "tasks must be distinct"),
        (["collect", "--robot_noise_ratio", "-1"], "robot_noise_ratio must be a finite number ≥ 0"),
        (["collect", "--episodes", "0"], "episodes must be ≥ 1, got 0"),
        (["bench", "render", "--dataset_id", "bad id"], "'bad id' is not a Minari dataset id"),
        (["bench", "render", "--dataset_id", "none/none-v0"], "is not in the local Minari store"),
        (["bench", "render", "--size", "-64"], "size"),
        (["bench", "render", "--max_steps", "0"], "max_steps"),
        (["bench", "env", "--steps", "0"], "steps"),
        (["bench", "env", "--n_envs", "0"], "n_envs"),
        (["bench", "env", "--torch_threads", "0"], "torch_threads"),
        (["bench", "expert", "--max_steps", "0"], "--max_steps: must be ≥ 1, got 0"),
        (["bench", "sampler", "--datamodule", "nodots"], "--datamodule nodots: no such class"),
        (["bench", "sampler", "--datamodule", "src.data.Nope"], "src.data.Nope: no such class"),
        (["bench", "sampler", "--device", "bogus"], "device 'bogus' is not a torch device"),
        (["bench", "sampler", "--guidance_scale", "nan"], "guidance_scale must be a finite"),
        (["bench", "sampler", "--num_episodes", "0"], "a number of episodes ≥ 1, or all; got '0'"),
        (["bench", "sac_update", "--config", "none.yaml"], "--config none.yaml: no such file"),
        (
            ["bench", "sac_update", "--config", "configs/rl/sac_state.yaml"]
            + ["--setting", "--algo ppo", "--setting", ""],
            "a setting cannot change --algo",
        ),
        (
            ["bench", "precision", "--drift_config", "none.yaml", "--drift_observations", "0"],
            "--drift_config applies with --drift_observations > 0 only",
        ),
        (["bench", "precision", "--drift_config", "none.yaml"], "none.yaml: no such file"),
        # A file of the other kind: named as such, with where it goes.
        (
            [
                "export",
                "--checkpoint",
                "checkpoints/ppo_dreamer_kettle.zip",
                "--out",
                "m.safetensors",
            ],
            "is a policy (.zip), not a subgoal model",
        ),
        (
            ["export_encoder", "--checkpoint", "checkpoints/encoder_tcn.safetensors"],
            "is already an export: export_encoder reads a FrameEncoder .ckpt",
        ),
    ],
)
def test_collect_and_benchmarks_refuse_bad_values_with_one_error(
    argv, message, tmp_path, monkeypatch, capsys
):
    """Before: Minari's, gymnasium's, numpy's or torch's tracebacks, or for collect a
    malformed id refused only after every episode was recorded."""
    # The repository's own files, by their paths in it.
    argv = [
        str(REPO / arg) if arg.startswith(("checkpoints/", "configs/")) else arg for arg in argv
    ]
    monkeypatch.chdir(tmp_path)  # nothing is written into the checkout
    assert _exit_code(argv) == 2
    err = capsys.readouterr().err
    assert "error:" in err and message in err and "Traceback" not in err


def test_evaluate_and_export_policy_point_a_checkpoints_folder_to_its_run(tmp_path, capsys):
    checkpoints = tmp_path / "run" / "checkpoints"
    checkpoints.mkdir(parents=True)
    (checkpoints / "latest.json").write_text(json.dumps({"model": "model_000000008.zip"}))
    for command in ("evaluate", "export_policy"):
        argv = [command, "--policy", str(checkpoints)]
        assert _exit_code([*argv, *(["--out", "x.zip"] if command == "export_policy" else [])]) == 2
        err = capsys.readouterr().err
        assert (
            f"is a run's checkpoints folder: name the run directory above it ({checkpoints.parent})"
            in err
        )
    # A --config that is not there is named as the one given, not as one to give.
    missing = tmp_path / "missing.yaml"
    argv = ["evaluate", "--policy", str(checkpoints.parent), "--config", str(missing)]
    (checkpoints.parent / "config.yaml").write_text("variant: x\n")
    assert _exit_code(argv) == 2
    assert f"--config {missing}: no such file" in capsys.readouterr().err


def test_a_forbidden_path_is_a_user_error_where_the_project_meets_it(capsys):
    """A PermissionError from the project's own open() or rename (a read-only folder)
    is one error line, as a missing file is; from inside a library it keeps its
    traceback. Root writes through chmod here, so the error is raised from code
    compiled under a project file name, which is all that exit_status goes by."""
    from src.utils.errors import PACKAGE_DIR, exit_status

    raising = "raise PermissionError(13, 'Permission denied', 'out/x.zip')"
    in_project = compile(raising, str(PACKAGE_DIR / "utils" / "io.py"), "exec")
    assert exit_status(lambda: exec(in_project)) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: [Errno 13] Permission denied: 'out/x.zip'"), err
    in_library = compile(raising, "/usr/lib/python3/somewhere.py", "exec")
    with pytest.raises(PermissionError):
        exit_status(lambda: exec(in_library))
