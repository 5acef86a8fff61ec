"""The subgoal network run by ONNX Runtime instead of PyTorch's eager CPU kernels.

A batch-1 dream on one CPU thread pays PyTorch's per-operator dispatch on every one of
the UNet's few hundred small operators; ONNX Runtime runs the same graph with fused
kernels and no Python between them, which makes a batch-1 forward markedly cheaper on
the CPU (the measured ratios per network: ``bench subgoal_nets --runtime torch onnx``,
docs/performance.md, "The cost of a dream").

:class:`OnnxNet` traces a :class:`~src.diffusion.unet.ConditionalUNet` into ONNX in
memory when it is built (about a second), checks the traced graph against the network
on a random input, and then answers the network's own call,
``net(noisy_future, timestep, current, task)``, so the samplers run it unchanged.
It runs float32 on the CPU only: the bfloat16 autocast and the GPUs stay with PyTorch.
"""

from __future__ import annotations

import io
import warnings

import numpy as np
import torch

from src.diffusion.unet import ConditionalUNet

# What the traced graph may differ from PyTorch by, in the network's output (residual
# frames in [-1, 1] units): float32 reassociation in fused kernels gives ≈ 3e-6 on the
# shipped models; a wrong trace (a shape-dependent branch taken differently) gives
# errors of order 0.1. 1e-4 is a fortieth of one uint8 level of the dream.
TOLERANCE = 1e-4
INPUT_NAMES = ("noisy_future", "timestep", "current", "task")


class OnnxNet:
    """``net`` as an ONNX Runtime session on ``threads`` CPU threads (default: torch's
    current number, the one setting the env already makes for its own process).

    The batch size may vary between calls. ``task`` None means the null task for a
    task-conditioned network, as for :class:`ConditionalUNet`.
    """

    def __init__(self, net: ConditionalUNet, threads: int | None = None) -> None:
        if threads is not None and threads < 1:
            raise ValueError(f"threads must be ≥ 1, got {threads}")
        self.net = net
        self._threads = threads  # as asked: None follows torch in whichever process runs it
        self._session = None
        self.max_abs_error = self._build_session()

    def _build_session(self) -> float:
        """Trace the network, open its session, and return how far it is from PyTorch."""
        import onnxruntime

        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = self._threads or torch.get_num_threads()
        options.inter_op_num_threads = 1
        # Several env processes share a few cores: a thread spinning while it waits for
        # work would take a core from a neighbour (ONNX Runtime spins by default).
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")
        options.add_session_config_entry("session.inter_op.allow_spinning", "0")
        self._session = onnxruntime.InferenceSession(
            _export(self.net), options, providers=["CPUExecutionProvider"]
        )
        self._input_names = [i.name for i in self._session.get_inputs()]
        return self._check_against_torch()

    # A session cannot be pickled. A copy sent to another process (SubprocVecEnv's
    # workers get the env's predictor so) builds its own from the network at its first
    # call: by then the worker has set its torch threads, which the session follows.
    def __getstate__(self) -> dict:
        return {"net": self.net, "threads": self._threads, "max_abs_error": self.max_abs_error}

    def __setstate__(self, state: dict) -> None:
        self.net, self._threads = state["net"], state["threads"]
        self.max_abs_error, self._session = state["max_abs_error"], None

    def __call__(
        self,
        noisy_future: torch.Tensor,
        timestep: torch.Tensor | int,
        current: torch.Tensor,
        task: torch.Tensor | None = None,
    ) -> torch.Tensor:
        if noisy_future.device.type != "cpu" or noisy_future.dtype != torch.float32:
            raise ValueError(
                "the ONNX Runtime network takes float32 CPU tensors, got "
                f"{noisy_future.dtype} on {noisy_future.device}; use runtime='torch' for "
                "bfloat16 or a GPU"
            )
        batch = noisy_future.shape[0]
        feeds = {
            "noisy_future": noisy_future.detach().contiguous().numpy(),
            "timestep": _per_sample(torch.as_tensor(timestep), batch),
            "current": current.detach().to(torch.float32).contiguous().numpy(),
        }
        task = self.net.class_labels(task, batch)
        if task is not None:
            feeds["task"] = task.detach().to(torch.long).reshape(batch).numpy()
        if self._session is None:  # a copy unpickled in this process
            self.max_abs_error = self._build_session()
        (output,) = self._session.run(None, {name: feeds[name] for name in self._input_names})
        return torch.from_numpy(output)

    def _check_against_torch(self) -> float:
        """The largest difference from the PyTorch network on a random batch of 2 at two
        timesteps; ``RuntimeError`` above :data:`TOLERANCE`."""
        generator = torch.Generator().manual_seed(0)
        shape = (2, self.net.image_channels, self.net.sample_size, self.net.sample_size)
        noisy = torch.randn(shape, generator=generator)
        current = torch.rand(shape, generator=generator) * 2 - 1
        task = None
        if self.net.task_vocabulary is not None:
            task = torch.tensor([0, self.net.null_task])
        timestep = torch.tensor([999, 10])
        with torch.inference_mode():
            expected = self.net(noisy, timestep, current, task)
        error = (self(noisy, timestep, current, task) - expected).abs().max().item()
        if not error <= TOLERANCE:  # NaN fails too
            raise RuntimeError(
                f"the ONNX Runtime graph of the subgoal network differs from PyTorch by "
                f"{error:.3g} (tolerance {TOLERANCE:g}); run it with runtime='torch'"
            )
        return error


def _per_sample(timestep: torch.Tensor, batch: int) -> np.ndarray:
    """One int64 timestep per sample, from a scalar, a (1,) or a (B,) tensor."""
    flat = timestep.detach().reshape(-1).to(torch.long)
    if flat.numel() not in (1, batch):
        raise ValueError(f"got {flat.numel()} timesteps for a batch of {batch}")
    return flat.expand(batch).contiguous().numpy()


class _Traceable(torch.nn.Module):
    """The network with every input a tensor, in the order of :data:`INPUT_NAMES`."""

    def __init__(self, net: ConditionalUNet) -> None:
        super().__init__()
        self.net = net

    def forward(self, noisy_future, timestep, current, task=None):
        return self.net(noisy_future, timestep, current, task)


def _export(net: ConditionalUNet) -> bytes:
    """The network as a serialized ONNX model with a free batch dimension.

    PyTorch's TorchScript exporter (``dynamo=False``) traces the shipped network in about
    a second; the dynamo exporter takes 15–20 s, once per env process. The tracer warns
    at diffusers' shape-dependent branches (large-batch ``contiguous``, a >2³¹-element
    guard), which do not change the result at any batch the env uses; the graph is
    checked against PyTorch after it is built (:meth:`OnnxNet._check_against_torch`).
    """
    size, channels = net.sample_size, net.image_channels
    frame = torch.zeros(1, channels, size, size)
    args = [frame, torch.tensor([999]), frame]
    names = list(INPUT_NAMES[:3])
    if net.task_vocabulary is not None:
        args.append(torch.zeros(1, dtype=torch.long))
        names.append("task")
    axes = {name: {0: "batch"} for name in names}
    buffer = io.BytesIO()
    traceable = _Traceable(net).eval()
    was_training = net.training
    with warnings.catch_warnings(), torch.inference_mode(False), torch.no_grad():
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        warnings.filterwarnings("ignore", category=DeprecationWarning)
        torch.onnx.export(
            traceable,
            tuple(args),
            buffer,
            input_names=names,
            output_names=["output"],
            dynamic_axes=axes,
            dynamo=False,
        )
    # The exporter restores the wrapper's mode, and the wrapper was built in eval mode;
    # the network's own is put back as it was, in case a caller had it training.
    net.train(was_training)
    return buffer.getvalue()
