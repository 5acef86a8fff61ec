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

import platform
from dataclasses import dataclass
from pathlib import Path

# The /proc/cpuinfo flags that change which float kernels run: AVX2 (and its FMA), the
# AVX-512 foundation, and the bfloat16 units (AVX512-BF16, AMX tiles and their bf16).
ISA_FEATURES = ("avx2", "avx512f", "avx512_bf16", "amx_tile", "amx_bf16")
CPUINFO = Path("/proc/cpuinfo")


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
