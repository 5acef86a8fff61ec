"""Whether a device multiplies bfloat16 natively: what the ``"auto"`` precisions of
imagination (``SubgoalPredictor``) and of SAC's first layers (``policy.first_layer_dtype``)
choose by.

bfloat16 pays only where the hardware has it: with bfloat16 matrix units it is faster
than float32, and where torch emulates it (a CPU with AVX2 only) it is many times slower,
for a dream and for SAC's first-layer product alike (the measurements, with the machines:
``python -m src.cli bench precision``; docs/performance.md, "Precision").
"""

from __future__ import annotations

import platform
from pathlib import Path

import torch

# torch's own checks of the CPU features its bfloat16 kernels (oneDNN) dispatch on:
# AMX tiles (Sapphire Rapids and later), AVX512-BF16 (Cooper Lake, Zen 4 and later).
# Private names, so a torch without them counts as a CPU without the units.
_CPU_BFLOAT16_CHECKS = ("_is_amx_tile_supported", "_is_avx512_bf16_supported")
# Ampere (compute capability 8.0) and later have bfloat16 tensor cores.
_CUDA_BFLOAT16_MAJOR = 8


def bfloat16_is_native(device: str | torch.device) -> bool:
    """True where ``device`` multiplies bfloat16 in hardware: a CPU with AMX or
    AVX512-BF16, an NVIDIA GPU of compute capability ≥ 8.0. False elsewhere (an AVX2 CPU,
    Apple MPS), where bfloat16 is emulated and slower than float32."""
    device = torch.device(device)
    if device.type == "cpu":
        return any(getattr(torch.cpu, name, lambda: False)() for name in _CPU_BFLOAT16_CHECKS)
    if device.type == "cuda":
        return torch.cuda.get_device_capability(device)[0] >= _CUDA_BFLOAT16_MAJOR
    return False


def cpu_description() -> str:
    """The CPU's model name and whether it has bfloat16 units, for beside a timing: these
    machines differ, and timings compare only on one CPU."""
    name = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    units = "bfloat16 units" if bfloat16_is_native("cpu") else "no bfloat16 units"
    return f"{name} ({units})"
