"""scripts/analysis/: the analyses behind figures the README and checkpoints/README.md
quote, run in small forms."""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ANALYSIS = Path(__file__).resolve().parents[1] / "scripts" / "analysis"


def _run(name: str, argv: list[str], monkeypatch, capsys) -> str:
    spec = importlib.util.spec_from_file_location(name, ANALYSIS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    monkeypatch.setattr(sys, "argv", [f"{name}.py", *argv])
    module.main()
    return capsys.readouterr().out


def test_policy_action_stats_reads_the_shipped_agents_action_std(monkeypatch, capsys):
    out = _run("policy_action_stats", ["--steps", "2"], monkeypatch, capsys)
    rows = dict(re.findall(r"^\s*(.+?): \[.*\]\s+mean ([\d.]+)$", out, re.MULTILINE))
    assert set(rows) == {"std", "|mean action|", "sampled outside bounds"}
    # The std the policy's weights hold, state-independent: checkpoints/README.md's 1.28.
    assert float(rows["std"]) == pytest.approx(1.28, abs=0.005)


def test_exploration_success_replays_the_same_draws_and_episodes(monkeypatch, capsys):
    argv = ["--episodes", "1", "--variants", "ppo_state", "--seed", "5"]
    first = _run("exploration_success", argv, monkeypatch, capsys)
    line = re.fullmatch(
        r"ppo_state: success ([\d.]+) \((\d)/1\), mean episode length ([\d.]+)\n", first
    )
    assert line, first
    assert float(line[1]) == int(line[2]) and 1 <= float(line[3]) <= 280
    assert _run("exploration_success", argv, monkeypatch, capsys) == first


def test_onnx_same_dreams_compares_both_runtimes_on_the_shipped_models(monkeypatch, capsys):
    out = _run("onnx_same_dreams", ["--frames", "2"], monkeypatch, capsys)
    lines = re.findall(
        r"^(.+): graph within (\S+) of PyTorch; (\d+) of (\d+) dream pixels differ, "
        r"by at most (\d+) grey level\(s\)$",
        out,
        re.MULTILINE,
    )
    assert [line[0] for line in lines] == [
        "checkpoints/subgoal_cpu.safetensors",
        "checkpoints/subgoal_patch2_distill.safetensors",
    ]
    for _, graph, moved, total, most in lines:
        assert float(graph) <= 1e-4 and int(total) == 2 * 64 * 64
        assert int(most) <= 1 and int(moved) < 0.01 * int(total)
