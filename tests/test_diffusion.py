"""The diffusion stage: network, DDPM LightningModule, LightningCLI, samplers, predictor,
sampler benchmark. Data comes from a synthetic moving-square data module, so these
tests need no dataset and take about 20 s on two CPU cores."""

from __future__ import annotations

import functools
import json
import warnings
from pathlib import Path

import lightning.pytorch as pl
import numpy as np
import pytest
import torch
from conftest import TINY_NET
from lightning.pytorch.plugins.io import TorchCheckpointIO
from torch.utils.data import DataLoader, TensorDataset

from src.bench.sampler import main as bench_main
from src.diffusion import sampling
from src.diffusion.cli import main as cli_main
from src.diffusion.cli import make_cli
from src.diffusion.module import SubgoalDDPM
from src.diffusion.predictor import SubgoalPredictor
from src.diffusion.sampling import SAMPLERS, make_scheduler, make_training_scheduler, sample_subgoal
from src.diffusion.unet import ConditionalUNet
from src.utils.frames import frames_to_unit_range, unit_range_to_frames

TINY_CONFIG = str(Path(__file__).resolve().parents[1] / "configs" / "diffusion" / "tiny.yaml")
DATA = f"{__name__}.MovingSquaresDataModule"


class MovingSquaresDataModule(pl.LightningDataModule):
    """Pairs of frames where a bright square moves 4 px right between I_t and I_{t+k}.

    Takes the same keyword arguments as ``FramePairDataModule`` (the dataset ones are
    ignored), so both the CLI config and ``bench sampler`` can swap it in.
    """

    def __init__(
        self,
        dataset_id: str = "synthetic",
        k: int = 5,
        num_episodes: int | None = None,
        image_size: int = 32,
        render_preset: str = "fast",
        tasks: list[str] | None = None,
        val_fraction: float = 0.2,
        split_seed: int = 0,
        batch_size: int = 4,
        cache_dir: str = "",
        num_pairs: int = 16,
        nan: bool = False,
    ) -> None:
        super().__init__()
        self.save_hyperparameters()  # as FramePairDataModule does: checkpoints record it
        self.image_size = image_size
        self.batch_size = batch_size
        self.num_pairs = num_pairs
        self.nan = nan

    def setup(self, stage: str | None = None) -> None:
        size, n = self.image_size, self.num_pairs
        current = torch.full((n, 1, size, size), -1.0)
        future = current.clone()
        for i in range(n):
            x, y = (3 * i) % (size - 12), (5 * i) % (size - 8)
            current[i, :, y : y + 8, x : x + 8] = 1.0
            future[i, :, y : y + 8, x + 4 : x + 12] = 1.0
        if self.nan:
            current[:] = float("nan")
        self.pairs = TensorDataset(current, future)

    def train_dataloader(self) -> DataLoader:
        return DataLoader(self.pairs, batch_size=self.batch_size, shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return DataLoader(self.pairs, batch_size=self.batch_size)

    test_dataloader = val_dataloader
    predict_dataloader = val_dataloader


@pytest.fixture(autouse=True, scope="module")
def cpu_only():
    """Lightning's ``auto`` and the predictor's ``auto`` must both pick the CPU.

    One intra-op thread: these networks are too small to gain from more, and on a
    shared 2-core machine a second spinning thread makes every step several times slower.
    """
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(torch.cuda, "is_available", lambda: False)
        patch.setattr(torch.backends.mps, "is_available", lambda: False)
        yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """``fit`` of the tiny preset for 8 steps (2 epochs) in its own directory."""
    root = tmp_path_factory.mktemp("tiny_run")
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(root)
        assert (
            cli_main(["fit", "--config", TINY_CONFIG, "--data", DATA, "--trainer.max_steps", "8"])
            == 0
        )
    return root


def _load(path: Path) -> dict:
    return torch.load(path, map_location="cpu", weights_only=True)


# -- network and samplers -------------------------------------------------------------


def test_default_network_is_the_papers():
    net = ConditionalUNet()
    assert 1.7e6 < sum(p.numel() for p in net.parameters()) < 1.9e6
    assert net.unet.config.in_channels == 2 and net.unet.config.out_channels == 1
    lowest = net.unet.down_blocks[-1]
    assert lowest.attentions[0].heads == 8
    assert [m.num_groups for m in net.modules() if isinstance(m, torch.nn.GroupNorm)][0] == 32


def test_network_rejects_a_size_it_cannot_halve():
    with pytest.raises(ValueError, match="divisible by patch_size × 2\\*\\*2 = 4"):
        ConditionalUNet(sample_size=30)


@pytest.mark.parametrize("sampler", SAMPLERS)
def test_samplers_are_deterministic_and_in_range(sampler, monkeypatch):
    torch.manual_seed(0)
    net = ConditionalUNet(**TINY_NET).eval()
    current = torch.rand(2, 1, 32, 32) * 2 - 1
    config = make_training_scheduler().config

    def draw(seed):
        generator = torch.Generator().manual_seed(seed)
        with torch.no_grad():
            return sample_subgoal(net, make_scheduler(sampler, config), current, 3, generator)

    first, again, other = draw(1), draw(1), draw(2)
    assert first.shape == current.shape and torch.isfinite(first).all()
    assert torch.equal(first, again)
    assert not torch.equal(first, other)
    # The range comes from the schedulers (clip_sample; DPM-Solver's thresholding), which
    # keep every x0 estimate in [-1, 1]: with frame_from_sample's final clamp taken out,
    # the untrained network's sample still ends in range (without the clipping it ends
    # tens to hundreds of units out), and at its bounds: the clipping is what held it.
    monkeypatch.setattr(sampling, "frame_from_sample", lambda current, sample, target: sample)
    raw = draw(1)
    assert raw.abs().max() <= 1.0 and (raw.abs() > 0.999).any()
    assert torch.equal(raw.clamp(-1.0, 1.0), first)


def test_frame_from_sample_clamps_to_the_frame_range():
    current = torch.tensor([-1.0, 0.0, 0.5, 1.0])
    sample = torch.tensor([-3.0, 0.25, 0.375, 2.0])
    frame = sampling.frame_from_sample(current, sample, "frame")
    assert frame.tolist() == [-1.0, 0.25, 0.375, 1.0]  # out of range clamped, the rest kept
    # residual: current + 2 · clamp(sample), then clamped to the frame range.
    residual = sampling.frame_from_sample(current, sample, "residual")
    assert residual.tolist() == pytest.approx([-1.0, 0.5, 1.0, 1.0])
    back = sampling.frame_from_sample(current, torch.tensor([0.0, -0.25, -0.5, -0.25]), "residual")
    assert back.tolist() == pytest.approx([-1.0, -0.5, -0.5, 0.5])


# -- the LightningModule --------------------------------------------------------------


def test_overfit_loss_falls_by_a_clear_factor():
    pl.seed_everything(0)
    model = SubgoalDDPM(
        ConditionalUNet(**TINY_NET), optimizer=functools.partial(torch.optim.AdamW, lr=3e-3)
    )
    losses = []

    class Record(pl.Callback):
        def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
            losses.append(outputs["loss"].item())

    trainer = pl.Trainer(
        accelerator="cpu",
        max_steps=100,
        limit_val_batches=0,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        callbacks=[Record()],
    )
    trainer.fit(model, MovingSquaresDataModule(num_pairs=4, batch_size=4))
    start, end = np.mean(losses[:5]), np.mean(losses[-20:])
    assert end < start / 4, (start, end)
    assert int(model.ema.num_updates) == 100


def test_gradient_checkpointing_gives_the_same_gradients():
    torch.manual_seed(0)
    plain = SubgoalDDPM(ConditionalUNet(**TINY_NET))
    checkpointed = SubgoalDDPM(ConditionalUNet(**TINY_NET), gradient_checkpointing=True)
    checkpointed.load_state_dict(plain.state_dict())
    data = MovingSquaresDataModule()
    data.setup()
    batch = next(iter(data.val_dataloader()))
    grads = []
    for model in (plain, checkpointed):
        model.train()
        torch.manual_seed(1)
        model.model_step(batch, model.net).backward()
        grads.append(torch.cat([p.grad.flatten() for p in model.net.parameters()]))
    assert checkpointed.net.unet.is_gradient_checkpointing
    torch.testing.assert_close(grads[0], grads[1])


def test_nan_loss_fails_clearly():
    data = MovingSquaresDataModule(nan=True)
    data.setup()
    model = SubgoalDDPM(ConditionalUNet(**TINY_NET))
    with pytest.raises(FloatingPointError, match="training loss is nan"):
        model.training_step(next(iter(data.train_dataloader())), 0)


def test_image_size_mismatch_fails_clearly():
    data = MovingSquaresDataModule(image_size=16)
    data.setup()
    model = SubgoalDDPM(ConditionalUNet(**TINY_NET))
    with pytest.raises(ValueError, match="image_size and model.net.sample_size"):
        model.training_step(next(iter(data.train_dataloader())), 0)


# -- LightningCLI: fit, checkpoints, resume, print_config -----------------------------


def test_fit_tiny_writes_checkpoints_metrics_and_images(tiny_run):
    checkpoints = tiny_run / "runs" / "diffusion" / "tiny" / "checkpoints"
    last = _load(checkpoints / "last.ckpt")
    assert last["global_step"] == 8 and last["epoch"] == 1
    assert int(last["state_dict"]["ema.num_updates"]) == 8
    assert last["subgoal_model"]["net"]["sample_size"] == 32
    assert len(list(checkpoints.glob("epoch=*-psnr=*.ckpt"))) == 1  # best on val/psnr

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    (events,) = (tiny_run / "runs" / "diffusion" / "tiny").glob("version_0/events.*")
    accumulator = EventAccumulator(str(events))
    accumulator.Reload()
    tags = accumulator.Tags()
    for metric in ("train/loss", "val/loss", "val/psnr", "val/ssim", "val/mse"):
        assert metric in tags["scalars"]
    assert "val/current_imagined_true" in tags["images"]


def test_resume_from_last_continues_step_count(tmp_path, monkeypatch):
    # A run of its own: ModelCheckpoint only picks up its state in the same directory.
    monkeypatch.chdir(tmp_path)
    args = ["fit", "--config", TINY_CONFIG, "--data", DATA]
    assert cli_main([*args, "--trainer.max_steps", "4"]) == 0
    last = Path("runs/diffusion/tiny/checkpoints/last.ckpt")
    assert _load(last)["global_step"] == 4
    assert cli_main([*args, "--trainer.max_steps", "8", "--ckpt_path", "last"]) == 0
    after = _load(last)
    assert after["global_step"] == 8 and after["epoch"] == 1
    assert int(after["state_dict"]["ema.num_updates"]) == 8
    adam_steps = {int(s["step"]) for s in after["optimizer_states"][0]["state"].values()}
    assert adam_steps == {8}
    assert not list(last.parent.glob("last-v*.ckpt"))  # resumed in place, no second "last"


@pytest.mark.parametrize("subcommand", ["validate", "test", "predict"])
def test_evaluation_subcommands_run_from_a_checkpoint(tiny_run, subcommand, monkeypatch):
    monkeypatch.chdir(tiny_run)
    checkpoint = "runs/diffusion/tiny/checkpoints/last.ckpt"
    args = [subcommand, "--config", TINY_CONFIG, "--data", DATA, "--ckpt_path", checkpoint]
    results = []
    run = getattr(pl.Trainer, subcommand)

    @functools.wraps(run)  # LightningCLI reads the subcommand's options off its signature
    def recording(trainer, *a, **k):
        results.append(run(trainer, *a, **k))
        return results[-1]

    monkeypatch.setattr(pl.Trainer, subcommand, recording)
    assert cli_main(args) == 0
    (result,) = results
    if subcommand == "predict":
        # A dream per pair of the 16, batch by batch, shaped as the frames.
        assert [tuple(batch.shape) for batch in result] == [(4, 1, 32, 32)] * 4
        assert all(torch.isfinite(batch).all() for batch in result)
    else:
        # The stage's own metrics, computed: the loss and the dreams' scores.
        (metrics,) = result
        stage = {"validate": "val", "test": "test"}[subcommand]
        assert {f"{stage}/loss", f"{stage}/psnr"} <= set(metrics)
        assert all(np.isfinite(value) for value in metrics.values())


def test_print_config_round_trips(tmp_path, capsys):
    def printed(config: str) -> str:
        with pytest.raises(SystemExit) as exit_info:
            cli_main(["fit", "--config", config, "--data", DATA, "--print_config"])
        assert exit_info.value.code in (0, None)
        return capsys.readouterr().out

    first = printed(TINY_CONFIG)
    assert "ConditionalUNet" in first
    (tmp_path / "printed.yaml").write_text(first)
    assert printed(str(tmp_path / "printed.yaml")) == first


def test_cli_trainer_uses_atomic_checkpoints_and_trains_in_bf16(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    args = ["--config", TINY_CONFIG, "--data", DATA, "--trainer.precision", "bf16-mixed"]
    cli = make_cli([*args, "--trainer.max_steps", "4", "--trainer.logger", "false"], run=False)
    assert type(cli.trainer.strategy.checkpoint_io) is TorchCheckpointIO
    cli.trainer.fit(cli.model, cli.datamodule)
    assert cli.trainer.global_step == 4  # one epoch, then validation
    assert torch.isfinite(cli.trainer.callback_metrics["val/psnr"])


@pytest.mark.parametrize("native", [True, False])
def test_cli_warns_of_bf16_training_where_bfloat16_is_emulated(tmp_path, monkeypatch, native):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: native)
    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: False)
    args = ["fit", "--config", TINY_CONFIG, "--data", DATA, "--trainer.max_steps", "1"]
    args += ["--trainer.logger", "false", "--trainer.precision"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        make_cli([*args, "bf16-mixed"])
        make_cli([*args, "32-true"])
    emulated = [w for w in caught if "without bfloat16 units" in str(w.message)]
    assert len(emulated) == (0 if native else 1)
    if emulated:
        assert "--trainer.precision bf16-mixed on a cpu" in str(emulated[0].message)
        assert "pass --trainer.precision 32-true" in str(emulated[0].message)


def test_lightnings_checkpoint_io_writes_atomically(tmp_path, monkeypatch):
    """Why the project has no checkpoint IO of its own: Lightning's default serialises to
    memory and writes through an fsspec transaction (temp file, then a move), so neither
    a failed serialisation nor a write that dies halfway touches the previous file."""
    from fsspec.implementations.local import LocalFileOpener

    io = TorchCheckpointIO()
    target = tmp_path / "last.ckpt"
    io.save_checkpoint({"step": 1}, target)

    class Unpicklable:
        def __reduce__(self):
            raise RuntimeError("cannot pickle")

    with pytest.raises(RuntimeError, match="cannot pickle"):
        io.save_checkpoint({"step": 2, "bad": Unpicklable()}, target)
    assert _load(target) == {"step": 1}

    write = LocalFileOpener.write

    def dies_halfway(self, data):
        write(self, data[: len(data) // 2])
        raise OSError("disk full")

    monkeypatch.setattr(LocalFileOpener, "write", dies_halfway)
    with pytest.raises(OSError, match="disk full"):
        io.save_checkpoint({"step": 3, "payload": torch.zeros(10_000)}, target)
    assert _load(target) == {"step": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["last.ckpt"]


# -- SubgoalPredictor -----------------------------------------------------------------


@pytest.fixture(scope="module")
def predictor(tiny_run):
    path = tiny_run / "runs" / "diffusion" / "tiny" / "checkpoints" / "last.ckpt"
    return SubgoalPredictor.from_checkpoint(path, device="auto", sampler="ddim", steps=3)


def test_predictor_uint8_in_uint8_out(predictor):
    assert predictor.image_size == 32 and predictor.device.type == "cpu"
    frames = np.random.default_rng(0).integers(0, 256, (3, 32, 32), dtype=np.uint8)
    out = predictor.predict(frames, generator=torch.Generator().manual_seed(0))
    assert isinstance(out, np.ndarray) and out.dtype == np.uint8 and out.shape == (3, 32, 32)
    again = predictor.predict(frames, generator=torch.Generator().manual_seed(0))
    np.testing.assert_array_equal(out, again)
    torch_out = predictor.predict(torch.from_numpy(frames), torch.Generator().manual_seed(0))
    assert torch_out.dtype == torch.uint8
    np.testing.assert_array_equal(torch_out.numpy(), out)


def test_predictor_float_in_float_out(predictor):
    frames = torch.rand(2, 1, 32, 32) * 2 - 1
    out = predictor.predict(frames, generator=torch.Generator().manual_seed(3))
    assert out.shape == (2, 1, 32, 32) and out.dtype == torch.float32
    assert torch.equal(out, predictor.predict(frames, generator=torch.Generator().manual_seed(3)))
    assert not torch.equal(out, predictor.predict(frames, torch.Generator().manual_seed(4)))
    # The float path dreams what the uint8 path dreams: the float dreams of uint8 frames'
    # [-1, 1] form, rounded to uint8, are the uint8 dreams of the same noise.
    uint8 = np.random.default_rng(1).integers(0, 256, (2, 32, 32), dtype=np.uint8)
    as_uint8 = predictor.predict(uint8, generator=torch.Generator().manual_seed(5))
    as_float = predictor.predict(
        frames_to_unit_range(torch.from_numpy(uint8)), torch.Generator().manual_seed(5)
    )
    np.testing.assert_array_equal(unit_range_to_frames(as_float).numpy(), as_uint8)


def test_predictor_rejects_wrong_frames(predictor):
    with pytest.raises(ValueError, match="frames are 64x64 but this model was trained on 32x32"):
        predictor.predict(np.zeros((1, 64, 64), dtype=np.uint8))
    with pytest.raises(ValueError, match=r"in \[-1, 1\]"):
        predictor.predict(torch.full((1, 1, 32, 32), 255.0))
    with pytest.raises(ValueError, match=r"\(B, H, W\)"):
        predictor.predict(np.zeros((1, 1, 32, 32), dtype=np.uint8))


def test_predictor_rejects_other_checkpoints(tmp_path):
    other = tmp_path / "other.ckpt"
    torch.save({"state_dict": {}, "epoch": 0}, other)
    with pytest.raises(ValueError, match="not a subgoal-model checkpoint"):
        SubgoalPredictor.from_checkpoint(other)
    garbage = tmp_path / "garbage.ckpt"
    garbage.write_bytes(b"not a checkpoint at all")
    with pytest.raises(ValueError, match="not a subgoal-model checkpoint"):
        SubgoalPredictor.from_checkpoint(garbage)


def test_weights_only_export_round_trips(predictor, tmp_path):
    path = predictor.save_weights(tmp_path / "subgoal.safetensors")
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["net"]["sample_size"] == 32
    loaded = SubgoalPredictor.from_checkpoint(path, sampler="ddim", steps=3)
    frames = np.full((2, 32, 32), 40, dtype=np.uint8)
    np.testing.assert_array_equal(
        loaded.predict(frames, torch.Generator().manual_seed(5)),
        predictor.predict(frames, torch.Generator().manual_seed(5)),
    )
    path.with_suffix(".json").unlink()
    with pytest.raises(FileNotFoundError, match="subgoal.json"):
        SubgoalPredictor.from_checkpoint(path)


# -- bench sampler --------------------------------------------------------------------


def test_bench_sampler_prints_table_then_json(tiny_run, capsys):
    checkpoint = tiny_run / "runs" / "diffusion" / "tiny" / "checkpoints" / "last.ckpt"
    args = ["--checkpoint", str(checkpoint), "--datamodule", DATA, "--dataset", "synthetic"]
    args += ["--pairs", "8", "--ddpm_pairs", "4", "--ddpm_steps", "8", "--steps", "2", "4"]
    args += ["--default_steps", "4", "--timing_repeats", "1"]
    assert bench_main(args) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].startswith("| sampler")
    report = json.loads(lines[-1])
    assert report["default"] == {"sampler": "ddim", "steps": 4}
    keys = {"sampler", "steps", "psnr", "psnr_moving", "ssim", "mse", "ms_b1", "ms_b8"}
    rows = report["rows"]
    assert all(keys <= row.keys() for row in rows)
    assert [(r["sampler"], r["steps"]) for r in rows] == [
        ("copy", 0),
        ("ddpm", 8),
        ("ddim", 2),
        ("ddim", 4),
        ("dpmsolver", 2),
        ("dpmsolver", 4),
    ]
    assert rows[1]["pairs"] == 4 and rows[2]["pairs"] == 8
    assert rows[0]["psnr_moving"] < rows[0]["psnr"]  # copying is wrong where things move
    assert report["targets"]["compute_ratio_vs_ddpm"] == 2.0
    # Synthetic pairs carry no kitchen tasks: no per-task rows, no direction score.
    assert report["per_task"] == {} and report["task_direction"] is None


def test_bench_sampler_defaults_and_no_ddpm(tiny_run, capsys):
    from src.bench.sampler import _parser
    from src.diffusion.predictor import SHIPPED_CHECKPOINT

    assert _parser().parse_args([]).checkpoint == [str(SHIPPED_CHECKPOINT)]
    checkpoint = tiny_run / "runs" / "diffusion" / "tiny" / "checkpoints" / "last.ckpt"
    args = ["--checkpoint", str(checkpoint), "--datamodule", DATA, "--pairs", "4"]
    args += ["--ddpm_pairs", "0", "--steps", "1", "--default_steps", "1", "--timing_repeats", "1"]
    assert bench_main(args) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert [r["sampler"] for r in report["rows"]] == ["copy", "ddim", "dpmsolver"]
    assert "within_0.5db_of_ddpm" not in report["targets"]
    with pytest.raises(SystemExit):
        bench_main([*args, "--pairs", "0"])


def test_checkpoint_records_its_training_data(tiny_run, tmp_path, capsys):
    checkpoint = tiny_run / "runs" / "diffusion" / "tiny" / "checkpoints" / "last.ckpt"
    predictor = SubgoalPredictor.from_checkpoint(checkpoint)
    assert predictor.data_config["image_size"] == 32
    assert set(predictor.data_config) <= {
        "dataset_id", "k", "num_episodes", "image_size", "render_preset", "tasks",
        "val_fraction", "test_fraction", "split_seed",
    }  # fmt: skip
    exported = SubgoalPredictor.from_checkpoint(predictor.save_weights(tmp_path / "w.safetensors"))
    assert exported.data_config == predictor.data_config
    # bench sampler scores the model's own validation split unless told otherwise.
    args = ["--checkpoint", str(checkpoint), "--datamodule", DATA, "--pairs", "4"]
    args += ["--ddpm_pairs", "2", "--ddpm_steps", "4", "--steps", "2", "--default_steps", "2"]
    assert bench_main([*args, "--timing_repeats", "1"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["dataset"] == predictor.data_config["dataset_id"]


def test_residual_target_round_trips_and_is_recorded(tmp_path):
    from src.diffusion.sampling import diffusion_target, frame_from_sample

    current = torch.rand(3, 1, 8, 8) * 2 - 1
    future = torch.rand(3, 1, 8, 8) * 2 - 1
    for target in ("frame", "residual"):
        x0 = diffusion_target(current, future, target)
        assert x0.abs().max() <= 1
        torch.testing.assert_close(frame_from_sample(current, x0, target), future)
    # "Nothing moves" is the zero residual: the copy-current frame.
    torch.testing.assert_close(
        frame_from_sample(current, torch.zeros_like(current), "residual"), current
    )
    with pytest.raises(ValueError, match="prediction_target"):
        diffusion_target(current, future, "velocity")

    model = SubgoalDDPM(ConditionalUNet(**TINY_NET), prediction_target="residual")
    checkpoint = {"state_dict": model.state_dict()}
    model.on_save_checkpoint(checkpoint)
    torch.save(checkpoint, tmp_path / "residual.ckpt")
    predictor = SubgoalPredictor.from_checkpoint(tmp_path / "residual.ckpt", device="cpu")
    assert predictor.prediction_target == "residual"
    exported = SubgoalPredictor.from_checkpoint(predictor.save_weights(tmp_path / "r.safetensors"))
    assert exported.prediction_target == "residual"


def test_export_command_writes_weights_the_env_can_load(tiny_run, tmp_path):
    from src.cli import main as project_main

    checkpoint = tiny_run / "runs" / "diffusion" / "tiny" / "checkpoints" / "last.ckpt"
    out = tmp_path / "model.safetensors"
    assert project_main(["export", "--checkpoint", str(checkpoint), "--out", str(out)]) == 0
    exported = SubgoalPredictor.from_checkpoint(out)
    original = SubgoalPredictor.from_checkpoint(checkpoint)
    frames = np.full((1, 32, 32), 90, dtype=np.uint8)
    np.testing.assert_array_equal(
        exported.predict(frames, torch.Generator().manual_seed(1)),
        original.predict(frames, torch.Generator().manual_seed(1)),
    )


def test_bf16_predictor_is_deterministic_and_close_to_fp32(tiny_run):
    path = tiny_run / "runs" / "diffusion" / "tiny" / "checkpoints" / "last.ckpt"
    fp32 = SubgoalPredictor.from_checkpoint(path, device="cpu", steps=3)
    bf16 = SubgoalPredictor.from_checkpoint(path, device="cpu", steps=3, precision="bf16")
    frames = torch.rand(2, 1, 32, 32) * 2 - 1
    first = bf16.predict(frames, torch.Generator().manual_seed(3))
    assert first.dtype == torch.float32
    torch.testing.assert_close(first, bf16.predict(frames, torch.Generator().manual_seed(3)))
    reference = fp32.predict(frames, torch.Generator().manual_seed(3))
    assert (first - reference).abs().mean() < 0.05
    with pytest.raises(ValueError, match="precision"):
        SubgoalPredictor.from_checkpoint(path, device="cpu", precision="fp8")


@pytest.mark.parametrize(("native", "chosen"), [(True, "bf16"), (False, "32")])
def test_auto_precision_is_bf16_only_on_a_cpu_with_bfloat16_units(
    tiny_run, monkeypatch, native, chosen
):
    # Emulated bfloat16 is far slower than float32 (docs/performance.md, "Precision").
    path = tiny_run / "runs" / "diffusion" / "tiny" / "checkpoints" / "last.ckpt"
    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: native)
    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: False)
    auto = SubgoalPredictor.from_checkpoint(path, device="cpu", steps=3, precision="auto")
    assert auto.precision == chosen
    explicit = SubgoalPredictor.from_checkpoint(path, device="cpu", steps=3, precision="bf16")
    assert explicit.precision == "bf16"  # what the user asks for stands
    frames = torch.rand(2, 1, 32, 32) * 2 - 1
    same = SubgoalPredictor.from_checkpoint(path, device="cpu", steps=3, precision=chosen)
    torch.testing.assert_close(
        auto.predict(frames, torch.Generator().manual_seed(3)),
        same.predict(frames, torch.Generator().manual_seed(3)),
    )


def test_sample_prediction_type_trains_on_x0_and_travels_to_the_predictor(tmp_path):
    model = SubgoalDDPM(ConditionalUNet(**TINY_NET), prediction_type="sample")
    current = torch.rand(2, 1, 32, 32) * 2 - 1
    future = current.clone()
    generator = torch.Generator().manual_seed(0)
    assert torch.isfinite(model.model_step((current, future), model.net, generator=generator))
    checkpoint = {"state_dict": model.state_dict()}
    model.on_save_checkpoint(checkpoint)
    torch.save(checkpoint, tmp_path / "x0.ckpt")
    predictor = SubgoalPredictor.from_checkpoint(tmp_path / "x0.ckpt", device="cpu", steps=2)
    assert predictor.noise_scheduler_config["prediction_type"] == "sample"
    with pytest.raises(ValueError, match="prediction_type"):
        SubgoalDDPM(ConditionalUNet(**TINY_NET), prediction_type="velocity")


def test_bench_sampler_flags_take_underscores_and_the_old_dashed_spelling():
    # One flag style across commands (--total_timesteps, --trainer.max_steps); the dashed
    # spellings that older READMEs used still parse, to the same options.
    from src.bench.sampler import _parser

    parser = _parser()
    new = parser.parse_args(["--default_steps", "2", "--ddpm_pairs", "0", "--cache_dir", "c"])
    old = parser.parse_args(["--default-steps", "2", "--ddpm-pairs", "0", "--cache-dir", "c"])
    assert vars(new) == vars(old)
    assert (new.default_steps, new.ddpm_pairs, new.cache_dir) == (2, 0, "c")
    assert "--default_steps" in parser.format_help()
