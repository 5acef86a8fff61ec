"""The cost of a dream: the space-to-depth network, FLOP counting, interleaved timing,
``bench subgoal_nets`` and ``bench sampler``'s defaults and several-model comparison."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest
import torch
from conftest import TINY_NET
from test_diffusion import DATA

from src.bench.sampler import _parser as sampler_parser
from src.bench.sampler import main as bench_sampler
from src.diffusion import cost
from src.diffusion.cost import dream_gflop, forward_gflop, interleaved_ms
from src.diffusion.predictor import INFERENCE_DEFAULTS, SubgoalPredictor
from src.diffusion.sampling import make_training_scheduler
from src.diffusion.unet import ConditionalUNet


def test_patch_size_folds_pixels_into_channels_and_back():
    torch.manual_seed(0)
    net = ConditionalUNet(**{**TINY_NET, "sample_size": 32, "patch_size": 2}).eval()
    # The diffusers UNet inside works at half the size on 4x the channels.
    assert net.unet.config.sample_size == 16 and net.unet.config.in_channels == 8
    assert net.unet.config.out_channels == 4
    noisy, current = torch.randn(2, 1, 32, 32), torch.randn(2, 1, 32, 32)
    out = net(noisy, torch.tensor([10, 500]), current)
    assert out.shape == (2, 1, 32, 32)
    # Each output pixel comes from its own channel of one folded position: changing one
    # input pixel changes outputs only through the network, and the fold is exact.
    inputs = torch.cat([noisy, current], dim=1)
    folded = torch.nn.functional.pixel_unshuffle(inputs, 2)
    with torch.no_grad():
        direct = net.unet(folded, torch.tensor([10, 500])).sample
    assert torch.equal(out.detach(), torch.nn.functional.pixel_shuffle(direct, 2))


def test_patch_size_must_divide_what_the_unet_halves():
    with pytest.raises(ValueError, match="patch_size × 2\\*\\*1 = 4"):
        ConditionalUNet(**{**TINY_NET, "sample_size": 30, "patch_size": 2})
    with pytest.raises(ValueError, match="patch_size must be ≥ 1"):
        ConditionalUNet(**{**TINY_NET, "patch_size": 0})


def test_configs_from_before_patch_size_build_the_unpatched_network():
    config = ConditionalUNet(**TINY_NET).config
    del config["patch_size"]
    assert ConditionalUNet.from_config(config).config["patch_size"] == 1


def test_patch_2_costs_about_a_quarter_of_the_flops():
    plain = forward_gflop(ConditionalUNet(**{**TINY_NET, "sample_size": 64}))
    patched = forward_gflop(ConditionalUNet(**{**TINY_NET, "sample_size": 64, "patch_size": 2}))
    # Every layer runs on a quarter of the positions; attention (quadratic in them) and
    # the stem's wider input move the ratio a little off 4.
    assert 3.5 < plain / patched < 4.6


def test_a_dream_counts_every_network_pass():
    net = ConditionalUNet(**TINY_NET)
    one_pass = forward_gflop(net)
    scheduler = dict(make_training_scheduler().config)
    for steps in (1, 3):
        predictor = SubgoalPredictor(net, scheduler, "cpu", steps=steps)
        assert dream_gflop(predictor) == pytest.approx(steps * one_pass, rel=0.02)


def test_interleaved_ms_times_each_in_turn(monkeypatch):
    # A clock that only the calls move, each by its own scripted seconds per round: the
    # two warm-up rounds (9 s) must not count, and the median is not the mean.
    clock = [0.0]
    monkeypatch.setattr(cost, "time", SimpleNamespace(perf_counter=lambda: clock[0]))
    seconds = {"a": [9.0, 9.0, 0.004, 0.001, 0.002], "b": [9.0, 9.0, 0.010, 0.030, 0.020]}
    calls = []

    def call(name):
        calls.append(name)
        clock[0] += seconds[name][calls.count(name) - 1]

    ms = interleaved_ms({"a": lambda: call("a"), "b": lambda: call("b")}, 3)
    assert ms == pytest.approx({"a": 2.0, "b": 20.0})
    assert calls == ["a", "b"] * 5  # 2 warm-up rounds, then 3 timed ones, alternating
    with pytest.raises(ValueError, match="rounds must be ≥ 1"):
        interleaved_ms({"a": lambda: None}, 0)


def test_bench_sampler_defaults_are_the_envs_inference_defaults():
    args = sampler_parser().parse_args([])
    assert (args.default_sampler, args.default_steps) == (
        INFERENCE_DEFAULTS["sampler"],
        INFERENCE_DEFAULTS["steps"],
    )
    assert args.precision == INFERENCE_DEFAULTS["precision"]
    assert args.guidance_scale == INFERENCE_DEFAULTS["guidance_scale"]
    assert args.runtime == INFERENCE_DEFAULTS["runtime"]


def test_bench_sampler_compares_models_on_the_same_pairs(tmp_path, capsys):
    torch.manual_seed(0)
    scheduler = dict(make_training_scheduler().config)
    paths = []
    for name, patch in (("plain", 1), ("patched", 2)):
        net = ConditionalUNet(**{**TINY_NET, "patch_size": patch})
        predictor = SubgoalPredictor(net, scheduler, "cpu", prediction_target="residual")
        paths.append(str(predictor.save_weights(tmp_path / f"{name}.safetensors")))
    args = ["--checkpoint", *paths, "--datamodule", DATA, "--pairs", "8", "--ddpm_pairs", "0"]
    args += ["--samplers", "ddim", "--steps", "1", "--timing_repeats", "2"]
    assert bench_sampler(args) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    models = report["models"]
    assert [m["checkpoint"] for m in models] == paths
    # The top level is the first model's report, with its cost.
    assert report["gflops"] == models[0]["gflops"] and report["rows"][0]["sampler"] == "copy"
    assert models[0]["gflops"] / models[1]["gflops"] > 3.0
    # Same pairs: copy-current scores the same for both.
    copies = [m["report"]["rows"][0]["psnr"] for m in models]
    assert copies[0] == copies[1]
    assert all(m["ms_per_dream"] > 0 for m in models)


def test_bench_sampler_refuses_models_of_different_sizes(tiny_models):
    args = ["--checkpoint", str(tiny_models[32]), str(tiny_models[64]), "--datamodule", DATA]
    with pytest.raises(ValueError, match="need one size"):
        bench_sampler(args)


@pytest.mark.slow
def test_bench_subgoal_nets_reports_each_candidate_against_the_shipped_network(capsys):
    from src.bench.subgoal_nets import CANDIDATES
    from src.bench.subgoal_nets import main as bench_nets

    assert bench_nets(["--rounds", "1"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    rows = {row["net"]: row for row in report["rows"]}
    assert list(rows) == list(CANDIDATES)
    assert rows["shipped network"]["gflops_ratio"] == 1.0
    assert rows["patch 2, mid attention only"]["gflops_ratio"] >= 4.0
    assert report["threads"] == 1 and report["cpu"]


def test_a_bare_shipped_model_name_pins_that_shipped_model(tmp_path, monkeypatch):
    from src.envs.frame_models import DEFAULT_CHECKPOINT, subgoal_checkpoint_path
    from src.utils.shipped import shipped_file

    monkeypatch.chdir(tmp_path)
    assert subgoal_checkpoint_path(None) == DEFAULT_CHECKPOINT
    assert subgoal_checkpoint_path("subgoal_cpu.safetensors") == shipped_file(
        "subgoal_cpu.safetensors"
    )
    assert subgoal_checkpoint_path("subgoal_cpu.safetensors").is_file()
    # A file of that name here is what the user means; so is any path with a directory.
    (tmp_path / "subgoal_cpu.safetensors").write_bytes(b"")
    assert subgoal_checkpoint_path("subgoal_cpu.safetensors") == tmp_path.joinpath(
        "subgoal_cpu.safetensors"
    ).relative_to(tmp_path)
    assert subgoal_checkpoint_path("models/x.safetensors") == tmp_path.joinpath(
        "models/x.safetensors"
    ).relative_to(tmp_path)


def test_train_timesteps_limit_the_times_trained_on():
    from src.diffusion.module import SubgoalDDPM

    seen = []

    class Recorder(ConditionalUNet):
        def forward(self, noisy, timestep, current, task=None):
            seen.append(timestep.clone())
            return super().forward(noisy, timestep, current, task)

    net = Recorder(**TINY_NET)
    batch = (torch.zeros(4, 1, 32, 32), torch.zeros(4, 1, 32, 32))
    one_step = SubgoalDDPM(net, prediction_type="sample", train_timesteps=(999, 1000))
    one_step.model_step(batch, net)
    assert seen[-1].tolist() == [999] * 4
    uniform = SubgoalDDPM(net, prediction_type="sample")
    uniform.model_step((torch.zeros(64, 1, 32, 32),) * 2, net, torch.Generator().manual_seed(0))
    assert len(set(seen[-1].tolist())) > 50  # all of [0, 1000)
    for bad in ((5, 5), (-1, 10), (0, 1001)):
        with pytest.raises(ValueError, match="train_timesteps must be"):
            SubgoalDDPM(ConditionalUNet(**TINY_NET), train_timesteps=bad)
