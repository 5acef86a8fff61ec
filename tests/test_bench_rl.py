"""``bench precision`` and ``bench sac_update`` in tiny forms: what each reports, and the
settings each refuses."""

from __future__ import annotations

import json
import tempfile

import pytest

from src.cli import main

ONE_ENV = "--env.vec_env dummy --env.n_envs 1 --sac.batch_size 32"


def _report(capsys) -> tuple[list[str], dict]:
    lines = capsys.readouterr().out.strip().splitlines()
    return lines, json.loads(lines[-1])


def test_bench_precision_times_both_precisions_and_measures_their_drift(tiny_models, capsys):
    argv = ["bench", "precision", "--checkpoint", str(tiny_models[32]), "--repeats", "1"]
    argv += ["--drift_config", "configs/rl/sac_state.yaml", "--drift_observations", "8"]
    assert main(argv) == 0
    lines, report = _report(capsys)
    assert any(line.startswith("| batch-1 DDIM-1 dream (32 px)") for line in lines)
    for part in (report["dream"], report["first_layer"]):
        ratio = part["bfloat16_ms"] / part["float32_ms"]
        assert part["bfloat16_over_float32"] == pytest.approx(ratio, rel=0.02, abs=0.01)
    assert report["first_layer"]["in_features"] == 8260  # sac_her_dreamer's critic input
    assert report["dream"]["frames"] == 4
    drift = report["sac_first_layer_drift"]
    assert drift["variant"] == "sac_state" and drift["observations"] == 8
    # The same weights in both, rounded differently: a difference, and a small one (a
    # policy whose weights were not copied over would be as far as its Q-values are big).
    for key in ("q_max_difference_over_max_q", "critic_gradient_difference_over_norm"):
        assert 0 < drift[key] < 0.05, key


def test_bench_sac_update_times_each_setting_against_the_first(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # SB3's default logger's folder
    settings = [ONE_ENV, f"{ONE_ENV} --policy.lean_actor_update false"]
    argv = ["bench", "sac_update", "--config", "configs/rl/sac_state.yaml", "--fill", "40"]
    argv += ["--steps", "2", "--repeats", "1"]
    assert main([*argv, "--setting", settings[0], "--setting", settings[1]]) == 0
    _, report = _report(capsys)
    assert [row["setting"] for row in report["rows"]] == settings
    first, second = report["rows"]
    assert first["of_the_first"] == 1.0 and first["ms_per_update"] > 0
    ratio = second["ms_per_update"] / first["ms_per_update"]
    assert second["of_the_first"] == pytest.approx(ratio, rel=0.01)
    assert not list(tmp_path.glob("SB3-*"))  # no empty logger folder left behind


def test_bench_sac_update_refuses_what_it_cannot_time(capsys):
    ppo = ["bench", "sac_update", "--config", "configs/rl/ppo_state.yaml"]
    assert main([*ppo, "--setting", ONE_ENV, "--setting", ONE_ENV]) == 2
    assert "is a ppo config; give a SAC one" in capsys.readouterr().err
    assert main(["bench", "sac_update", "--setting", ONE_ENV]) == 2
    assert "give at least two --setting" in capsys.readouterr().err
