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


def autocast_context(device: torch.device, enabled: bool = True):
    """bf16 autocast: on CPUs with AMX it makes convolutions ~2x faster; a no-op when disabled."""
    if not enabled:
        return contextlib.nullcontext()
    return torch.autocast(device_type=device.type, dtype=torch.bfloat16)
