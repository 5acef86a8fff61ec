"""The env's default dream is ``subgoal_patch2_distill`` in float32 under ONNX Runtime on
every CPU, and a saved policy keeps the subgoal model it was trained with, by hash: the
shipped agent's YAML pins subgoal_cpu, playing refuses a model of another hash, and
``export_policy`` writes the model's name and hash into every export."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch
import yaml

from src.cli import main as cli_main
from src.diffusion import predictor as predictor_module
from src.diffusion.predictor import (
    INFERENCE_DEFAULTS,
    SHIPPED_CHECKPOINT,
    SHIPPED_MODEL_NAME,
    TEACHER_CHECKPOINT,
    TEACHER_MODEL_NAME,
    resolve_runtime,
)
from src.envs.frame_models import DEFAULT_CHECKPOINT, ImaginationSettings
from src.rl.config import parse_config
from src.rl.evaluate import SHIPPED_POLICY, load_policy, read_model_record
from src.utils.io import file_sha256
from src.utils.shipped import shipped_file

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

SHIPPED_CONFIG = SHIPPED_POLICY.with_suffix(".yaml")


def _files(weights: Path) -> list[Path]:
    return [weights, weights.with_suffix(".json")]


def _copy_shipped_policy(directory: Path, name: str = "agent") -> Path:
    """The shipped agent's three files under ``directory`` as ``<name>.*``; the zip."""
    directory.mkdir(parents=True, exist_ok=True)
    for suffix in (".zip", ".npz", ".yaml"):
        shutil.copyfile(SHIPPED_POLICY.with_suffix(suffix), directory / f"{name}{suffix}")
    return directory / f"{name}.zip"


def _without_pin(text: str) -> str:
    """A policy YAML's text less its subgoal-model record and its checkpoint kwarg."""
    lines = [
        line
        for line in text.splitlines()
        if "sha256" not in line and not line.strip().startswith("checkpoint:")
    ]
    return "\n".join(lines) + "\n"


# -- the env's default dream ------------------------------------------------------------


def test_the_envs_default_model_is_the_distilled_student():
    assert SHIPPED_MODEL_NAME == "subgoal_patch2_distill.safetensors"
    assert DEFAULT_CHECKPOINT == SHIPPED_CHECKPOINT == shipped_file(SHIPPED_MODEL_NAME)
    assert all(path.is_file() for path in _files(DEFAULT_CHECKPOINT))
    # The teacher, which the shipped agent dreams with, still ships beside it.
    assert TEACHER_MODEL_NAME == "subgoal_cpu.safetensors" != SHIPPED_MODEL_NAME
    assert all(path.is_file() for path in _files(TEACHER_CHECKPOINT))
    # Both dream 64 px lite frames toward the same tasks: one env for either.
    models = (DEFAULT_CHECKPOINT, TEACHER_CHECKPOINT)
    configs = [json.loads(path.with_suffix(".json").read_text()) for path in models]
    assert configs[0]["net"]["task_vocabulary"] == configs[1]["net"]["task_vocabulary"]
    assert configs[0]["data"]["image_size"] == configs[1]["data"]["image_size"] == 64
    assert configs[0]["data"]["render_preset"] == configs[1]["data"]["render_preset"] == "lite"


def test_the_default_dream_is_float32_under_onnx_runtime_on_every_cpu(monkeypatch):
    # Not "auto": the default precision does not depend on the CPU's bfloat16 units.
    assert INFERENCE_DEFAULTS["precision"] == "32"
    cpu = torch.device("cpu")
    assert resolve_runtime(INFERENCE_DEFAULTS["runtime"], cpu, INFERENCE_DEFAULTS["precision"]) == (
        "onnx"
    )
    # Loaded as the env loads it with no kwargs, on a CPU with bfloat16 units and on one
    # without: the same precision and runtime.
    for native in (True, False):
        monkeypatch.setattr(predictor_module, "bfloat16_is_native", lambda device, n=native: n)
        predictor = ImaginationSettings.from_env_kwargs({}).load()
        assert (predictor.precision, predictor.runtime) == ("32", "onnx"), native
        assert predictor.net.config["patch_size"] == 2  # the distilled student's network


# -- the shipped agent keeps its model ---------------------------------------------------


def test_the_shipped_agent_pins_subgoal_cpu_by_name_and_hash():
    text = SHIPPED_CONFIG.read_text()
    config = parse_config(["--config", str(SHIPPED_CONFIG)])[0]
    assert config.env.kwargs["checkpoint"] == TEACHER_MODEL_NAME
    assert read_model_record(text) == {
        path.name: file_sha256(path) for path in _files(TEACHER_CHECKPOINT)
    }
    # It is not the default's hash: the pin is what keeps the agent on its model.
    assert file_sha256(TEACHER_CHECKPOINT) != file_sha256(DEFAULT_CHECKPOINT)
    assert "2026-12-24" in text  # the dated line on why the pin was added


def test_playing_a_policy_whose_model_has_another_hash_is_refused(tmp_path, capsys):
    zip_path = _copy_shipped_policy(tmp_path / "wrong")
    config = zip_path.with_suffix(".yaml")
    found = file_sha256(TEACHER_CHECKPOINT)
    wrong = ("0" if found[0] != "0" else "1") + found[1:]
    config.write_text(config.read_text().replace(found, wrong))

    with pytest.raises(ValueError, match="has sha256") as refused:
        load_policy(zip_path, seed=0)
    message = str(refused.value)
    assert str(config) in message and str(TEACHER_CHECKPOINT) in message
    assert f"exported with sha256 {wrong}" in message and f"has sha256 {found}" in message
    assert "Fix:" in message

    # The command lines: one error line, no traceback, before anything runs.
    out_dir = tmp_path / "quickstart"
    for argv in (
        ["evaluate", "--policy", str(zip_path), "--episodes", "1"],
        ["quickstart", "--policy", str(zip_path), "--out", str(out_dir)],
    ):
        assert cli_main(argv) == 2, argv
        captured = capsys.readouterr()
        assert captured.err.startswith("error: "), argv
        assert wrong in captured.err and found in captured.err, argv
        assert "Traceback" not in captured.err, argv
    assert "[1]" not in captured.out and not out_dir.exists()  # quickstart recorded nothing


def test_a_policy_whose_pin_was_dropped_is_refused(tmp_path):
    # The record kept, the checkpoint kwarg gone: the env would load the default.
    zip_path = _copy_shipped_policy(tmp_path / "unpinned")
    config = zip_path.with_suffix(".yaml")
    lines = [line for line in config.read_text().splitlines() if "checkpoint:" not in line]
    config.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=f"its env loads the subgoal model {DEFAULT_CHECKPOINT}"):
        load_policy(zip_path, seed=0)

    # An export from before the record that names no model relied on the old default.
    config.write_text(_without_pin(config.read_text()))
    with pytest.raises(ValueError, match=f"checkpoint: {TEACHER_MODEL_NAME}"):
        load_policy(zip_path, seed=0)


# -- export_policy records the model ------------------------------------------------------


def _exported_record(out: Path) -> tuple[dict, dict[str, str] | None, str]:
    text = out.with_suffix(".yaml").read_text()
    return yaml.safe_load(text), read_model_record(text), text


def test_export_policy_writes_the_models_name_and_hash(tmp_path):
    from src.rl.export_policy import export_policy

    # A config that names its model: the name stays, the hashes are the file's.
    out = tmp_path / "again" / "agent.zip"
    written = export_policy(SHIPPED_POLICY, out)
    values, record, _ = _exported_record(out)
    expected = {path.name: file_sha256(path) for path in _files(TEACHER_CHECKPOINT)}
    assert values["env"]["kwargs"]["checkpoint"] == TEACHER_MODEL_NAME
    assert record == written["subgoal_model"] == expected
    load_policy(out, seed=0)[1].close()  # and it plays back

    # A config that names none dreams with the default: the export names the default.
    bare = tmp_path / "bare.yaml"
    bare.write_text(_without_pin(SHIPPED_CONFIG.read_text()))
    out = tmp_path / "default" / "agent.zip"
    written = export_policy(SHIPPED_POLICY, out, config=bare)
    values, record, text = _exported_record(out)
    assert values["env"]["kwargs"]["checkpoint"] == SHIPPED_MODEL_NAME
    assert record == {path.name: file_sha256(path) for path in _files(DEFAULT_CHECKPOINT)}
    assert f"env.kwargs.checkpoint {SHIPPED_MODEL_NAME}: the env's default" in text


def test_export_policy_refuses_a_run_that_trained_with_another_model(tmp_path, capsys):
    """A run whose fingerprint says it trained with subgoal_cpu, and whose config names
    no model (so it now resolves to the new default), is not exported with the default."""
    from src.rl.export_policy import main as export_main
    from src.rl.records.fingerprint import record_run_fingerprint

    run_dir = tmp_path / "ppo_dreamer" / "seed0"
    checkpoints = run_dir / "checkpoints"
    checkpoints.mkdir(parents=True)
    shutil.copyfile(SHIPPED_POLICY, checkpoints / "model_000000008.zip")
    shutil.copyfile(SHIPPED_POLICY.with_suffix(".npz"), checkpoints / "normalization_000000008.npz")
    (run_dir / "config.yaml").write_text(_without_pin(SHIPPED_CONFIG.read_text()))
    trained = parse_config(["--config", str(SHIPPED_CONFIG)])[0]  # dreams with subgoal_cpu
    record_run_fingerprint(run_dir, trained, "float32", 0)

    out = tmp_path / "out" / "agent.zip"
    argv = ["--policy", str(checkpoints / "model_000000008.zip"), "--out", str(out)]
    assert export_main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and f"checkpoint: {TEACHER_MODEL_NAME}" in err
    assert file_sha256(TEACHER_CHECKPOINT) in err and file_sha256(DEFAULT_CHECKPOINT) in err
    assert not out.exists()
    # Playing it is refused alike, from its run directory or its checkpoint, before any
    # episode: it would act toward dreams of a model it never saw.
    latest = {"model": "model_000000008.zip", "normalization": "normalization_000000008.npz"}
    (checkpoints / "latest.json").write_text(json.dumps(latest))
    for policy in (run_dir, checkpoints / "model_000000008.zip"):
        with pytest.raises(ValueError, match="would dream with another model"):
            load_policy(policy, seed=0)

    # Told the model it trained with, it exports, pinned to that model.
    assert export_main([*argv, "--config", str(SHIPPED_CONFIG)]) == 0
    values, record, _ = _exported_record(out)
    assert values["env"]["kwargs"]["checkpoint"] == TEACHER_MODEL_NAME
    assert record == {path.name: file_sha256(path) for path in _files(TEACHER_CHECKPOINT)}


def test_export_policy_keeps_every_earlier_file_it_would_replace(tmp_path, capsys):
    """An export replaces all three files or none, an existing one only with
    --overwrite, and never the policy it exports (whose header says where it came from)."""
    from src.rl.export_policy import main as export_main

    source = tmp_path / "shipped" / "agent.zip"
    source.parent.mkdir()
    for suffix in (".zip", ".npz", ".yaml"):
        shutil.copyfile(SHIPPED_POLICY.with_suffix(suffix), source.with_suffix(suffix))
    header = source.with_suffix(".yaml").read_text()
    assert export_main(["--policy", str(source), "--out", str(source), "--overwrite"]) == 2
    assert "is the policy being exported" in capsys.readouterr().err
    assert source.with_suffix(".yaml").read_text() == header

    out = tmp_path / "out" / "agent.zip"
    out.parent.mkdir()
    out.write_text("an earlier export")
    out.with_suffix(".yaml").mkdir()  # the last file it writes cannot be written
    argv = ["--policy", str(source), "--out", str(out)]
    assert export_main([*argv, "--overwrite"]) == 2
    assert "agent.yaml: that is a directory" in capsys.readouterr().err
    assert out.read_text() == "an earlier export" and not out.with_suffix(".npz").exists()
    out.with_suffix(".yaml").rmdir()
    assert export_main(argv) == 2
    assert "exists; pass --overwrite to replace it" in capsys.readouterr().err
    assert out.read_text() == "an earlier export"
    assert export_main([*argv, "--overwrite"]) == 0
    assert out.read_bytes()[:2] == b"PK" and out.with_suffix(".npz").is_file()
    # Exported again, it still says which run and commit trained it (before: "from
    # <the copy>, trained from commit(s) unknown").
    text = out.with_suffix(".yaml").read_text()
    assert "# from runs/ppo_dreamer/seed0/checkpoints/model_000151552.zip (step 151552)" in text
    assert "trained from commit(s) b34b44994f02e8c4faeff35b06590efa35da7e3a." in text
    assert f"# (exported again, from {source}.)" in text
