"""The CPU a process runs on, as far as it decides float results: its vendor and the
instruction-set features that pick the kernels torch, oneDNN and ONNX Runtime run.

Two machines of one **CPU kind** (same vendor, same features of :data:`ISA_FEATURES`)
run the same kernels; across kinds the same seed and code can train another run
(measured: docs/design.md, "CPUs differ"). The model name is recorded beside the kind,
not in it: on a virtual machine it is often generic ("AMD EPYC") and names no feature.

Read from ``/proc/cpuinfo`` (Linux) without importing torch, so that ``compare`` can
describe a kind without it.
"""

from __future__ import annotations

import os
import platform
from dataclasses import dataclass
from pathlib import Path

# The /proc/cpuinfo flags that change which float kernels run: AVX2 (and its FMA), the
# AVX-512 foundation, and the bfloat16 units (AVX512-BF16, AMX tiles and their bf16).
ISA_FEATURES = ("avx2", "avx512f", "avx512_bf16", "amx_tile", "amx_bf16")
CPUINFO = Path("/proc/cpuinfo")
# The environment variables that pick other float kernels on one machine: torch's
# vectorised ops, MKL's and oneDNN's instruction sets, numpy's dispatch and OpenBLAS's
# core. Set to cap an AVX-512 machine at AVX2, the first five did not make it train the
# AVX2 machine's run: they changed a run that came back row for row without them
# (docs/design.md, "CPUs differ"). So a run records the ones that are set. This project's
# machines set OPENBLAS_CORETYPE=Haswell in their own environment.
KERNEL_ENVIRONMENT = (
    "ATEN_CPU_CAPABILITY",
    "MKL_CBWR",
    "MKL_ENABLE_INSTRUCTIONS",
    "ONEDNN_MAX_CPU_ISA",
    "DNNL_MAX_CPU_ISA",
    "NPY_DISABLE_CPU_FEATURES",
    "NPY_ENABLE_CPU_FEATURES",
    "OPENBLAS_CORETYPE",
)


@dataclass(frozen=True)
class CpuKind:
    """``vendor`` and ``features`` decide the kind; ``model`` is what the CPU calls
    itself. ``features`` is None where they cannot be read (no ``/proc/cpuinfo``)."""

    vendor: str
    model: str
    features: tuple[str, ...] | None


def read_cpu_kind(cpuinfo: Path = CPUINFO) -> CpuKind:
    """This machine's CPU kind, from the first processor of ``cpuinfo``; where there is
    no such file (macOS, Windows), the vendor is the machine's architecture and the
    features are unknown."""
    fields: dict[str, str] = {}
    try:
        text = cpuinfo.read_text(errors="replace")
    except OSError:
        text = None
    if text is None:
        machine = platform.machine() or "unknown"
        return CpuKind(machine, platform.processor() or machine, None)
    for line in text.splitlines():
        if not line.strip():
            if fields:  # the first processor's block is enough: they are alike
                break
            continue
        key, _, value = line.partition(":")
        fields.setdefault(key.strip(), value.strip())
    # x86 names its flags "flags"; ARM its "Features", none of which are in ISA_FEATURES.
    flags = set((fields.get("flags") or fields.get("Features") or "").split())
    vendor = fields.get("vendor_id") or fields.get("CPU implementer") or platform.machine()
    model = fields.get("model name") or fields.get("Model") or platform.processor() or vendor
    return CpuKind(vendor or "unknown", model, tuple(f for f in ISA_FEATURES if f in flags))


def describe_kind(vendor: str, features: list[str] | tuple[str, ...] | None) -> str:
    """``AuthenticAMD avx2``, ``GenuineIntel avx2+avx512f+amx_tile``: a kind as the
    tables name it."""
    if features is None:
        return f"{vendor} (features unknown)"
    return f"{vendor} {'+'.join(features) or 'no ' + '/'.join(ISA_FEATURES[:2])}"


def kernel_environment() -> dict[str, str]:
    """The variables of :data:`KERNEL_ENVIRONMENT` that this process has set, by name."""
    return {name: os.environ[name] for name in KERNEL_ENVIRONMENT if name in os.environ}
