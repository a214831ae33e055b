"""One ``device`` setting for every agent: ``auto`` picks CUDA when present, else the CPU."""

from __future__ import annotations

import contextlib

import torch

DEVICES = ("auto", "cpu", "cuda")


def resolve_device(device: str | torch.device = "auto") -> torch.device:
    """Map ``"auto" | "cpu" | "cuda" | "cuda:N"`` (or a ``torch.device``) to a ``torch.device``."""
    if isinstance(device, torch.device):
        return device
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device == "cpu" or device.startswith("cuda"):
        if device.startswith("cuda") and not torch.cuda.is_available():
            raise ValueError(f"device {device!r} requested but CUDA is not available; valid here: auto, cpu")
        return torch.device(device)
    raise ValueError(f"unknown device {device!r}; valid devices: {', '.join(DEVICES)}")


PRECISIONS = ("auto", "bf16", "fp32")


def native_bf16(device: torch.device) -> bool:
    """True where bf16 matmuls/convolutions run in hardware: CUDA, or a CPU with AVX-512-BF16 or AMX.

    Measured on an AVX2-only EPYC: the D3QN batch-32 update took ~5x longer under bf16 autocast than in fp32
    (emulated bf16). On an AVX-512-BF16 EPYC (Zen 4, no AMX), one thread: a 256x256 product 2.0x fp32's speed, the
    Nature CNN's forward and backward at batch 32 1.9-2.2x (16.6 against 31-37 ms), one TD3 seed's whole loop 1.26x
    (``benchmarks/results/bench_td3.txt``).
    """
    if device.type == "cuda":
        return True
    try:
        flags = open("/proc/cpuinfo").read()
    except OSError:
        return False
    return any(f in flags for f in (" avx512_bf16", " amx_bf16"))


def use_bf16(precision: str, device: torch.device) -> bool:
    """Whether ``precision`` (``auto`` | ``bf16`` | ``fp32``) means bf16 autocast on ``device``: ``auto`` picks it
    only where it is native (``native_bf16``), so an AVX2-only CPU stays in fp32 by itself."""
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; valid: {', '.join(PRECISIONS)}")
    return precision == "bf16" or (precision == "auto" and native_bf16(device))


def autocast_context(device: torch.device, enabled: bool = True):
    """bf16 autocast: on CPUs with AMX it makes convolutions ~2x faster; a no-op when disabled."""
    if not enabled:
        return contextlib.nullcontext()
    return torch.autocast(device_type=device.type, dtype=torch.bfloat16)


_ALLOCATOR_TUNED = False


def keep_freed_memory() -> bool:
    """Stop glibc from handing large freed blocks back to the kernel (once per process; Linux only).

    Every training step allocates the same few-MB activations again. By default glibc serves blocks of
    that size with fresh ``mmap`` pages and unmaps them on ``free``, so each step page-faults the memory in
    again: measured here (one thread, D3QN update at batch 32) ~2,100 page faults and 10 ms of system time
    per update, 137 ms against 111 ms with this setting. ``mallopt`` raises the mmap threshold to 1 GiB and
    the trim threshold to 2 GiB, so freed blocks stay in the heap and are reused. The cost: the process
    keeps its peak memory. Returns True when the setting was applied (now or before).
    """
    global _ALLOCATOR_TUNED
    if _ALLOCATOR_TUNED:
        return True
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6")
        m_trim_threshold, m_mmap_threshold = -1, -3  # <malloc.h>
        ok = libc.mallopt(m_mmap_threshold, 1 << 30) == 1 and libc.mallopt(m_trim_threshold, (1 << 31) - 1) == 1
    except (OSError, AttributeError):  # not glibc (macOS, Windows, musl): nothing to do
        return False
    _ALLOCATOR_TUNED = ok
    return ok
