"""The encoder stage: each objective fits through its LightningCLI on the tiny preset,
exports and loads back to the same z, encodes frames in every accepted form and refuses
the rest; the UNet-pooled encoder is the subgoal UNet's own mid block; the routing of
``fit`` tells encoder configs from subgoal-model ones; the measures and the benchmark
(tiny) give what they claim. Data: the conftest's random-action kitchen dataset."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from src.encoder.cli import main as encoder_cli
from src.encoder.cli import make_cli
from src.encoder.data import EpisodeSegments
from src.encoder.encoder import FrameEncoderModel
from src.encoder.export import main as export_main
from src.encoder.losses import vae_loss, vip_loss
from src.encoder.measures import linear_probe_r2, spearman
from src.encoder.module import FrameEncoder
from src.encoder.nets import fixed_projection
from src.encoder.routing import ENCODER_CLI, SUBGOAL_CLI, lightning_cli_module
from src.utils.frames import frames_to_unit_range

REPO = Path(__file__).resolve().parents[1]
TINY = str(REPO / "configs" / "encoder" / "tiny.yaml")
DATASET = "test/kitchen-random-v0"
TRAINED = {
    "autoencoder": [],
    "beta_vae": ["--model.beta", "0.1"],
    "time_contrastive": ["--model.objective", "time_contrastive"],
}


@pytest.fixture(autouse=True, scope="module")
def cpu_one_thread():
    """One intra-op thread (these nets are tiny; a second thread only contends on a shared
    machine) and the CPU for Lightning's ``auto``."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(torch.cuda, "is_available", lambda: False)
        yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def fitted(random_kitchen_dataset, tmp_path_factory):
    """``fit`` of tiny.yaml (3 steps) for each trained candidate through the encoder CLI's
    ``main``, each in its own directory, one frame cache for all; then each exported."""
    root = tmp_path_factory.mktemp("encoder_fits")
    cache = str(root / "cache")
    runs = {}
    for kind, options in TRAINED.items():
        run = root / kind
        run.mkdir()
        argv = ["fit", "--config", TINY, "--data.dataset_id", DATASET, "--data.cache_dir", cache]
        with pytest.MonkeyPatch.context() as patch:
            patch.chdir(run)
            assert encoder_cli([*argv, *options]) == 0
        last = run / "runs" / "encoder" / "tiny" / "checkpoints" / "last.ckpt"
        out = root / f"{kind}.safetensors"
        assert export_main(["--checkpoint", str(last), "--out", str(out)]) == 0
        runs[kind] = {"last": last, "export": out}
    return {"runs": runs, "cache": cache}


def _frames(count: int, size: int = 32, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (count, size, size), dtype=np.uint8)


# -- fit, checkpoints, export ---------------------------------------------------------


def test_each_objective_fits_through_the_cli_and_checkpoints_its_steps(fitted):
    for kind, run in fitted["runs"].items():
        checkpoint = torch.load(run["last"], map_location="cpu", weights_only=True)
        assert checkpoint["global_step"] == 3, kind
        assert checkpoint["frame_encoder"]["kind"] == kind
        best = [p for p in run["last"].parent.glob("epoch=*-loss=*.ckpt")]
        assert len(best) == 1, kind
        loss = float(best[0].stem.rsplit("loss=", 1)[1])
        assert math.isfinite(loss) and loss > 0, kind


def test_fit_resumes_from_last_and_refuses_a_missing_last(fitted, tmp_path, monkeypatch):
    """The subgoal CLI's --ckpt_path last behaviour, inherited: resume where the run
    stopped; in a directory without a last checkpoint, an error naming it."""
    argv = ["fit", "--config", TINY, "--data.dataset_id", DATASET]
    argv += ["--data.cache_dir", fitted["cache"], "--ckpt_path", "last"]
    (tmp_path / "empty").mkdir()
    monkeypatch.chdir(tmp_path / "empty")
    with pytest.raises(FileNotFoundError, match="no last checkpoint"):
        encoder_cli(argv)
    # A copy of the 3-step run, so that the other tests still read that run.
    shutil.copytree(fitted["runs"]["autoencoder"]["last"].parents[4], tmp_path / "run")
    monkeypatch.chdir(tmp_path / "run")
    assert encoder_cli([*argv, "--trainer.max_epochs", "2"]) == 0
    last = Path("runs/encoder/tiny/checkpoints/last.ckpt")
    assert torch.load(last, map_location="cpu", weights_only=True)["global_step"] == 6


def test_export_gives_the_modules_own_z(fitted):
    frames = _frames(5)
    for kind, run in fitted["runs"].items():
        module = FrameEncoder.load_from_checkpoint(run["last"], map_location="cpu")
        model = FrameEncoderModel.from_file(run["export"])
        expected = module.encode(frames_to_unit_range(torch.from_numpy(frames))).numpy()
        # ema_decay 0.5 over 3 steps: the trained weights differ from the exported EMA ones,
        # so an export of the wrong weights fails here.
        raw = module.nets["encoder"](frames_to_unit_range(torch.from_numpy(frames))).detach()
        assert not np.allclose(raw.numpy(), expected, atol=1e-5), kind
        np.testing.assert_allclose(model.encode(frames), expected, atol=1e-5, err_msg=kind)
        assert model.kind == kind and model.latent_dim == 8 and model.image_size == 32
        assert model.data_config["dataset_id"] == DATASET
        assert model.data_config["test_fraction"] == 0.25  # the split travels with it
        assert json.loads(run["export"].with_suffix(".json").read_text())["format"]


def test_unet_pooled_is_the_subgoal_unets_mid_block_and_fit_refuses_it(
    tiny_models, random_kitchen_dataset, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    model_options = ["--model.objective", "unet_pooled"]
    model_options += ["--model.subgoal_model", str(tiny_models[32])]
    data_options = ["--data.dataset_id", DATASET, "--data.cache_dir", str(tmp_path / "c")]
    out = tmp_path / "pooled.safetensors"
    argv = ["--config", TINY, *model_options, *data_options, "--out", str(out)]
    assert export_main(argv) == 0
    model = FrameEncoderModel.from_file(out)
    assert model.kind == "unet_pooled" and model.latent_dim == 8

    # The UNet's own forward, run as the dream runs it (zeros for the noise's mean, the
    # last diffusion time, no task): its mid block's output, pooled and projected.
    from src.diffusion.predictor import SubgoalPredictor

    net = SubgoalPredictor.from_checkpoint(tiny_models[32], device="cpu").net
    captured = []
    net.unet.mid_block.register_forward_hook(lambda _m, _i, output: captured.append(output))
    frames = _frames(3)
    unit = frames_to_unit_range(torch.from_numpy(frames))
    with torch.no_grad():
        net(torch.zeros_like(unit), torch.tensor([999]), unit)
    width = net.config["block_out_channels"][-1]
    expected = captured[0].mean(dim=(2, 3)) @ fixed_projection(width, 8, seed=0)
    np.testing.assert_allclose(model.encode(frames), expected.numpy(), atol=1e-5)

    with pytest.raises(ValueError, match="export_encoder --config"):
        encoder_cli(["fit", "--config", TINY, *model_options, *data_options])


def test_the_export_refuses_what_is_not_a_frame_encoder(tiny_models, tmp_path):
    with pytest.raises(ValueError, match="not a frame encoder's config"):
        FrameEncoderModel.from_file(tiny_models[32])  # a subgoal model's export
    damaged = tmp_path / "damaged.ckpt"
    damaged.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a frame-encoder checkpoint"):
        export_main(["--checkpoint", str(damaged), "--out", str(tmp_path / "x.safetensors")])


def test_presets_build_the_candidates_they_name():
    expected = {
        "ae": ("autoencoder", 0.0),
        "vae": ("autoencoder", 0.02),
        "tcn": ("time_contrastive", 0.0),
        "unet_pooled": ("unet_pooled", 0.0),
    }
    kinds = set()
    for name, (objective, beta) in expected.items():
        config = str(REPO / "configs" / "encoder" / f"{name}.yaml")
        cli = make_cli(["--config", config, "--trainer.logger", "false"], run=False)
        assert isinstance(cli.model, FrameEncoder)
        assert (cli.model.hparams.objective, cli.model.hparams.beta) == (objective, beta)
        assert cli.model.hparams.latent_dim == 64 and cli.datamodule.image_size == 64
        # Every candidate holds out the subgoal model's test episodes.
        assert (cli.datamodule.val_fraction, cli.datamodule.test_fraction) == (0.1, 0.1)
        kinds.add(cli.model.kind)
    assert kinds == {"autoencoder", "beta_vae", "time_contrastive", "unet_pooled"}


# -- inference API --------------------------------------------------------------------


def test_encode_takes_each_frame_form_and_batches_alike(fitted):
    model = FrameEncoderModel.from_file(fitted["runs"]["time_contrastive"]["export"])
    frames = _frames(5)
    z = model.encode(frames)
    assert isinstance(z, np.ndarray) and z.dtype == np.float32 and z.shape == (5, 8)
    as_torch = model.encode(torch.from_numpy(frames)[:, None])  # (B, 1, H, W) uint8
    assert isinstance(as_torch, torch.Tensor) and as_torch.dtype == torch.float32
    np.testing.assert_allclose(as_torch.numpy(), z, atol=1e-6)
    unit = frames_to_unit_range(torch.from_numpy(frames))
    np.testing.assert_allclose(model.encode(unit).numpy(), z, atol=1e-6)
    np.testing.assert_allclose(model.encode(frames, batch_size=2), z, atol=1e-5)
    assert not np.allclose(z[0], z[1])  # different frames, different codes


def test_encode_names_what_is_wrong_with_frames(fitted):
    model = FrameEncoderModel.from_file(fitted["runs"]["autoencoder"]["export"])
    with pytest.raises(ValueError, match="frames are 16x16 but this encoder takes 32x32"):
        model.encode(_frames(2, size=16))
    with pytest.raises(TypeError, match="uint8"):
        model.encode(_frames(2).astype(np.int32))
    with pytest.raises(ValueError, match=r"\[-1, 1\]"):
        model.encode(torch.full((1, 1, 32, 32), 3.0))
    with pytest.raises(ValueError, match=r"\(B, H, W\) or \(B, 1, H, W\)"):
        model.encode(_frames(1)[0])


# -- routing of python -m src.cli fit -------------------------------------------------


def test_fit_routes_encoder_configs_to_the_encoder_cli(tmp_path):
    for preset in sorted((REPO / "configs" / "encoder").glob("*.yaml")):
        assert lightning_cli_module(["fit", "--config", str(preset)]) == ENCODER_CLI, preset
        assert lightning_cli_module(["fit", f"--config={preset}"]) == ENCODER_CLI
    for preset in sorted((REPO / "configs" / "diffusion").glob("*.yaml")):
        assert lightning_cli_module(["fit", "--config", str(preset)]) == SUBGOAL_CLI, preset
    composed = ["fit", "--config", str(REPO / "configs/diffusion/cpu.yaml"), "--config", TINY]
    assert lightning_cli_module(composed) == ENCODER_CLI
    assert (
        lightning_cli_module(["fit", "--model", "src.encoder.module.FrameEncoder"]) == ENCODER_CLI
    )
    assert lightning_cli_module(["fit", "--config", str(tmp_path / "missing.yaml")]) == SUBGOAL_CLI
    broken = tmp_path / "broken.yaml"
    broken.write_text("model: [unclosed\n")
    assert lightning_cli_module(["fit", "--config", str(broken)]) == SUBGOAL_CLI
    assert lightning_cli_module(["fit", "--help"]) == SUBGOAL_CLI


# -- data and objectives ---------------------------------------------------------------


def test_segments_lie_inside_one_episode_in_time_order():
    # Frame i shows the gray level i: a served frame tells which frame it is.
    frames = np.repeat(np.arange(30, dtype=np.uint8)[:, None, None], 4, axis=1).repeat(4, 2)
    episodes = [(0, 9), (10, 29)]  # two episodes, frames 0-9 and 10-29
    first = np.array([a for a, b in episodes for _ in range(a, b + 1)])
    last = np.array([b for a, b in episodes for _ in range(a, b + 1)])
    dataset = EpisodeSegments(frames, np.arange(30), first, last, seed=3)

    def index(frame: torch.Tensor) -> int:
        return int(round((float(frame.mean()) + 1.0) * 127.5))

    for item in range(len(dataset)):
        got = {key: index(value) for key, value in dataset[item].items()}
        assert got["frame"] == item
        assert first[item] <= got["start"] <= got["current"] < got["next"] <= got["goal"]
        assert got["next"] == got["current"] + 1 and got["goal"] <= last[item]
        assert {key: index(v) for key, v in dataset[item].items()} == got  # seeded: fixed
    draws = {index(EpisodeSegments(frames, [0], [0], [29], None)[0]["goal"]) for _ in range(20)}
    assert len(draws) > 1  # unseeded: a new segment each time


def test_vip_prefers_an_embedding_whose_distance_counts_the_steps():
    rng = np.random.default_rng(0)
    length, batch = 40, 256
    start = rng.integers(0, length - 1, batch)
    end = np.array([rng.integers(s + 1, length) for s in start])
    step = np.array([rng.integers(s, e) for s, e in zip(start, end, strict=True)])
    indices = [start, step, step + 1, end]

    def loss(embedding: np.ndarray) -> float:
        z = [torch.tensor(embedding[i], dtype=torch.float32)[:, None] for i in indices]
        return float(vip_loss(*z, gamma=0.98, negatives=2, generator=torch.Generator())[0])

    counting = np.arange(length, dtype=np.float64)  # distance to the goal = steps to it
    shuffled = rng.permutation(counting)
    assert loss(counting) < loss(shuffled) - 1.0


def test_vae_loss_is_the_mse_at_beta_zero_and_adds_the_kl():
    frames = torch.rand(4, 1, 8, 8) * 2 - 1
    reconstruction = torch.rand(4, 1, 8, 8) * 2 - 1
    mean, log_variance = torch.ones(4, 3), torch.zeros(4, 3)
    mse = F.mse_loss(reconstruction, frames)
    plain, _ = vae_loss(reconstruction, frames, mean, log_variance, beta=0.0)
    torch.testing.assert_close(plain, mse)
    # KL(N(1, 1) ‖ N(0, 1)) = ½ per dimension: 1.5 nats a frame, over 64 pixels.
    weighted, parts = vae_loss(reconstruction, frames, mean, log_variance, beta=0.5)
    torch.testing.assert_close(parts["kl"], torch.tensor(1.5))
    torch.testing.assert_close(weighted, mse + 0.5 * 1.5 / 64)


# -- measures ----------------------------------------------------------------------------


def test_linear_probe_r2_is_one_on_linear_data_and_low_on_noise():
    rng = np.random.default_rng(0)
    x_train, x_test = rng.normal(size=(60, 5)), rng.normal(size=(40, 5))
    weights, bias = rng.normal(size=(5, 3)), rng.normal(size=3)
    r2 = linear_probe_r2(x_train, x_train @ weights + bias, x_test, x_test @ weights + bias)
    np.testing.assert_allclose(r2, 1.0, atol=1e-9)
    noise = linear_probe_r2(x_train, rng.normal(size=(60, 1)), x_test, rng.normal(size=(40, 1)))
    assert noise[0] < 0.3
    constant = linear_probe_r2(x_train, np.ones((60, 1)), x_test, np.ones((40, 1)))
    assert np.isnan(constant[0])  # nothing to explain
    # A joint that only jitters (the sim's noise, 1e-4) has no motion to explain: NaN
    # beside a minimum range, not an R² of minus millions.
    jitter = 1e-4 * rng.normal(size=(40, 1))
    assert linear_probe_r2(x_train, np.full((60, 1), 0.5), x_test, jitter)[0] < -1e3
    flat = np.full((60, 1), 0.5)
    assert np.isnan(linear_probe_r2(x_train, flat, x_test, jitter, min_range=0.01)[0])


def test_spearman_of_monotone_sequences_and_ties():
    steps = np.arange(10)
    assert spearman(steps, steps**3) == pytest.approx(1.0)
    assert spearman(steps, -np.exp(steps)) == pytest.approx(-1.0)
    assert math.isnan(spearman(steps, np.ones(10)))
    # Ties take their average rank: ranks of [1, 2, 2, 3] are [1, 2.5, 2.5, 4].
    expected = np.corrcoef([1, 2.5, 2.5, 4], [1, 2, 3, 4])[0, 1]
    assert spearman(np.array([1, 2, 2, 3]), np.arange(4)) == pytest.approx(expected)


def test_fixed_projection_keeps_distances_when_it_widens():
    points = torch.randn(6, 4)
    widened = points @ fixed_projection(4, 10, seed=1)
    torch.testing.assert_close(torch.cdist(widened, widened), torch.cdist(points, points))


def test_the_choice_follows_the_target_then_the_stated_order():
    from src.encoder.measures import choose, meets_target

    ranking = [
        {"scorer": "pixel", "goal": "true", "above_random": 0.6, "above_still": 0.8},
        {"scorer": "pixel", "goal": "dream", "above_random": 0.55, "above_still": 0.7},
        {"scorer": "a", "goal": "true", "above_random": 0.7, "above_still": 0.95},
        {"scorer": "a", "goal": "dream", "above_random": 0.6, "above_still": 0.92},
        {"scorer": "b", "goal": "true", "above_random": 0.9, "above_still": 0.99},
        {"scorer": "b", "goal": "dream", "above_random": 0.5, "above_still": 0.99},
    ]
    assert meets_target(ranking, "a") and not meets_target(ranking, "b")
    rows = [
        {"scorer": "ae", "kind": "autoencoder", "meets_target": False, "rank_dream": 0.9},
        {"scorer": "tcn", "kind": "time_contrastive", "meets_target": False, "rank_dream": 0.1},
    ]
    fallback = choose(rows)
    assert fallback["encoder"] == "tcn" and not fallback["meets_target"]
    assert "stated before measuring" in fallback["reason"]
    rows[0]["meets_target"] = True
    assert choose(rows)["encoder"] == "ae"


def test_mean_interval_resamples_states_and_pairs_two_scorers():
    from src.encoder.measures import mean_interval

    rng = np.random.default_rng(0)
    values = (rng.random(97) < 0.85).astype(float)
    low, high = mean_interval(values)
    # About ±2 standard errors of a proportion near 0.85 on 97 states (≈ 0.036 each).
    assert low < values.mean() < high and 0.1 < high - low < 0.2
    assert mean_interval(values) == (low, high)  # seeded: the same interval again
    # Paired: a scorer that agrees with another on all but 3 of 97 states differs from
    # it by a narrow interval, narrower than either scorer's own.
    other = values.copy()
    other[:3] = 1 - other[:3]
    paired = mean_interval(values, other)
    assert paired[1] - paired[0] < (high - low) / 2
    assert mean_interval(np.ones(5)) == (1.0, 1.0)
    assert all(np.isnan(mean_interval(np.ones(1))))
    with pytest.raises(ValueError, match="one number per state"):
        mean_interval(np.ones((3, 2)))


# -- the benchmark -------------------------------------------------------------------------


def test_bench_encoder_runs_in_a_tiny_form_and_its_json_parses(fitted, tiny_models, capsys):
    from src.bench.encoder import main as bench_main

    exports = [str(fitted["runs"][kind]["export"]) for kind in ("autoencoder", "time_contrastive")]
    argv = ["--encoders", *exports, "--subgoal_model", str(tiny_models[32])]
    argv += ["--runtime", "torch", "--precision", "32", "--random", "2", "--probe_frames", "20"]
    # The tiny episodes barely move the objects: every joint's R² counts here.
    argv += ["--probe_min_range", "0"]
    argv += ["--timing_repeats", "1", "--cache_dir", fitted["cache"]]
    assert bench_main(argv) == 0
    output = capsys.readouterr().out
    for section in ("ranking:", "progress:", "probe:", "cost:", "summary"):
        assert section in output
    report = json.loads(output.strip().splitlines()[-1], parse_constant=pytest.fail)
    scorers = {row["scorer"] for row in report["ranking"]}
    assert scorers == {"pixel", "autoencoder", "time_contrastive"}
    assert len(report["ranking"]) == 6 and report["states"] == 13 - 5  # one test episode
    for row in report["ranking"]:
        assert 0.0 <= row["above_random"] <= 1.0
        low, high = row["random_95"]  # the interval over states holds its mean
        assert low <= row["above_random"] <= high
        # Each encoder beside pixel distance on the same states; pixel against none.
        assert ("random_vs_pixel_95" in row) == (row["scorer"] != "pixel")
    # Restored and stepped with the recorded action, the kitchen lands where the dataset
    # went, but for the robot's observation noise (±0.001 rad).
    assert report["restore_gap_rad"] < 0.01
    assert {row["features"] for row in report["probe"]} >= {"autoencoder", "pixel PCA-8"}
    assert all(row["gflop"] > 0 and row["ms_per_frame"] > 0 for row in report["cost"])
    summary = {row["scorer"]: row for row in report["summary"]}
    for name in ("autoencoder", "time_contrastive"):  # each section reaches the summary
        assert summary[name]["probe_r2"] is not None and summary[name]["gflop"] > 0
        assert summary[name]["rank_dream"] == next(
            r["above_random"]
            for r in report["ranking"]
            if r["scorer"] == name and r["goal"] == "dream"
        )
    assert report["choice"]["encoder"] in {"autoencoder", "time_contrastive"}
