"""The subgoal network under ONNX Runtime: the same outputs as PyTorch, chosen by
``runtime`` ("auto": where it can run), refused where it cannot, and carried into the
env's worker processes."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch
from conftest import TINY_NET

import src.envs  # noqa: F401  (registers DreamerKitchen-v0)
from src.diffusion.onnx_runtime import TOLERANCE, OnnxNet
from src.diffusion.predictor import SubgoalPredictor, resolve_runtime
from src.diffusion.sampling import make_training_scheduler
from src.diffusion.unet import ConditionalUNet

TASKS = ["kettle", "microwave"]


def _net(**change) -> ConditionalUNet:
    torch.manual_seed(0)
    return ConditionalUNet(**{**TINY_NET, **change}).eval()


@pytest.mark.parametrize(
    "change",
    [{"task_vocabulary": TASKS, "patch_size": 2}, {}],
    ids=["task-conditioned, 2x2 patches", "unconditioned"],
)
def test_onnx_net_answers_as_the_network_does_at_any_batch(change):
    net = _net(**change)
    onnx = OnnxNet(net, threads=1)
    assert onnx.max_abs_error <= TOLERANCE
    for batch in (1, 3):
        noisy, current = torch.randn(batch, 1, 32, 32), torch.rand(batch, 1, 32, 32) * 2 - 1
        task = None
        if net.task_vocabulary is not None:
            task = torch.tensor([0, 2, 1][:batch])  # 2: the null task
        for timestep in (torch.tensor(999), torch.tensor([500]), 7):
            with torch.inference_mode():
                expected = net(noisy, timestep, current, task)
            got = onnx(noisy, timestep, current, task)
            assert got.shape == expected.shape
            assert (got - expected).abs().max().item() <= TOLERANCE
    if net.task_vocabulary is not None:  # no task: the null task, as the network does it
        with torch.inference_mode():
            expected = net(noisy, 999, current)
        assert (onnx(noisy, 999, current) - expected).abs().max().item() <= TOLERANCE
    else:
        with pytest.raises(ValueError, match="not task-conditioned"):
            onnx(noisy, 999, current, torch.zeros(batch, dtype=torch.long))


def test_a_graph_that_differs_from_the_network_is_refused(monkeypatch):
    import src.diffusion.onnx_runtime as onnx_runtime

    other = _net()
    with torch.no_grad():
        for parameter in other.parameters():
            parameter.add_(0.05)
    real_export = onnx_runtime._export
    monkeypatch.setattr(onnx_runtime, "_export", lambda net: real_export(other))
    with pytest.raises(RuntimeError, match="differs from PyTorch .*runtime='torch'"):
        OnnxNet(_net())


def test_onnx_net_refuses_bfloat16_inputs():
    onnx = OnnxNet(_net(), threads=1)
    frame = torch.zeros(1, 1, 32, 32, dtype=torch.bfloat16)
    with pytest.raises(ValueError, match="float32 CPU tensors.*runtime='torch'"):
        onnx(frame, 999, frame)


def test_auto_chooses_onnx_runtime_only_for_float32_on_the_cpu():
    cpu = torch.device("cpu")
    assert resolve_runtime("auto", cpu, "32") == "onnx"
    assert resolve_runtime("auto", cpu, "bf16") == "torch"
    assert resolve_runtime("auto", torch.device("cuda"), "32") == "torch"
    assert resolve_runtime("torch", cpu, "32") == "torch"
    with pytest.raises(ValueError, match="runtime='onnx' runs float32 on the CPU.*bf16"):
        resolve_runtime("onnx", cpu, "bf16")
    with pytest.raises(ValueError, match="runtime must be one of"):
        resolve_runtime("tensorrt", cpu, "32")


def _predictor(runtime: str) -> SubgoalPredictor:
    net = _net(task_vocabulary=TASKS, patch_size=2)
    scheduler = dict(make_training_scheduler().config)
    return SubgoalPredictor(
        net, scheduler, "cpu", steps=1, prediction_target="residual", runtime=runtime
    )


def test_dreams_under_onnx_runtime_are_pytorchs_to_one_level_and_survive_pickling():
    torch_predictor, onnx_predictor = _predictor("torch"), _predictor("onnx")
    assert (torch_predictor.runtime, onnx_predictor.runtime) == ("torch", "onnx")
    assert _predictor("auto").runtime == "onnx"
    frames = np.random.default_rng(0).integers(0, 256, (4, 32, 32), dtype=np.uint8)
    tasks = ["kettle", None, "microwave", "kettle"]

    def dream(predictor):
        return predictor.predict(frames, torch.Generator().manual_seed(3), tasks=tasks)

    expected, got = dream(torch_predictor), dream(onnx_predictor)
    # Float32 sums in another order can move a pixel across a rounding boundary.
    assert np.abs(expected.astype(int) - got).max() <= 1
    assert (expected != got).mean() < 0.01
    # SubprocVecEnv sends the env's predictor to its workers by pickle: the session is
    # rebuilt there from the network, and dreams the same.
    copy = pickle.loads(pickle.dumps(onnx_predictor))
    assert copy.runtime == "onnx"
    np.testing.assert_array_equal(dream(copy), got)


def test_the_env_runs_its_model_with_the_runtime_it_is_given(tiny_models):
    import gymnasium as gym

    observations = {}
    for runtime in ("torch", "onnx", "auto"):
        env = gym.make(
            "DreamerKitchen-v0",
            checkpoint=str(tiny_models[32]),
            sampler_runtime=runtime,
            sampler_precision="32",
            disable_env_checker=True,
        )
        observation, _ = env.reset(seed=0)
        assert env.unwrapped.predictor.runtime == ("onnx" if runtime == "auto" else runtime)
        observations[runtime] = observation["desired_goal"].astype(int)
        env.close()
    assert np.abs(observations["torch"] - observations["onnx"]).max() <= 1
    np.testing.assert_array_equal(observations["onnx"], observations["auto"])


def test_a_dream_under_onnx_runtime_counts_the_flops_of_its_network():
    from src.diffusion.cost import dream_gflop, forward_gflop

    predictor = _predictor("onnx")
    assert dream_gflop(predictor) == pytest.approx(forward_gflop(predictor.net), rel=0.02)
    assert predictor.with_runtime("torch").runtime == "torch"


def test_a_pickled_copy_opens_its_session_at_its_first_call_on_the_threads_set_by_then():
    # SubprocVecEnv unpickles the env's predictor in a worker before the worker sets its
    # torch threads; the copy's session must follow the threads set after that.
    copy = pickle.loads(pickle.dumps(OnnxNet(_net())))
    assert copy._session is None
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        frame = torch.zeros(1, 1, 32, 32)
        with torch.inference_mode():
            expected = copy.net(frame, 999, frame)
        assert (copy(frame, 999, frame) - expected).abs().max().item() <= TOLERANCE
        assert copy._session.get_session_options().intra_op_num_threads == 2
    finally:
        torch.set_num_threads(before)
