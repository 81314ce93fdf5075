"""The seeding helper, the device and precision helpers, the choice of env processes, the machine's description."""

from __future__ import annotations

import os
import platform
import random
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch


def seed_everything(seed: int) -> torch.Generator:
    """Seed python, numpy and torch; returns a torch.Generator (seeded `seed`) for the masking RNG.

    Environments are seeded separately: env i of a vector env with `seed + i` at its first reset.
    """
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    return torch.Generator().manual_seed(seed)


def resolve_device(name: str = "auto") -> torch.device:
    """'auto' -> cuda when available, else cpu; 'cpu' / 'cuda' as given (cuda must exist)."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name not in ("cpu", "cuda"):
        raise ValueError(f"unknown device {name!r}; choose auto, cpu or cuda")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("device 'cuda' requested but torch sees no CUDA GPU")
    return torch.device(name)


@contextmanager
def subnormals_flushed():
    """Flush subnormal floats (below 1.2e-38) to zero on the CPU inside the block, and stop after it.

    A peaked attention softmax or a critic with tiny gradients makes subnormals, and x86 CPUs compute with them many
    times slower than with normal floats: some trained networks update 1.5x slower for it. They lie far below the
    precision float32 losses are computed to, so flushing them leaves learning as it is. Yields whether the CPU
    supports it.
    """
    supported = torch.set_flush_denormal(True)
    try:
        yield supported
    finally:
        torch.set_flush_denormal(False)


PRECISIONS = ("auto", "fp32", "bf16")


def resolve_precision(name: str, device: torch.device, has_attention: bool) -> str:
    """'auto' -> bf16 autocast for the BERT models (`has_attention`) on cuda, else fp32 (on AVX2 CPUs bf16 runs
    slower: bench (a))."""
    if name not in PRECISIONS:
        raise ValueError(f"unknown precision {name!r}; choose {', '.join(PRECISIONS)}")
    if name == "auto":
        return "bf16" if device.type == "cuda" and has_attention else "fp32"
    return name


def autocast(device: torch.device, precision: str) -> torch.autocast:
    """The forward pass in bf16 where `precision` says so; losses are then taken in fp32 by the caller."""
    return torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == "bf16")


ENV_PROCESS_CHOICES = ("auto", "on", "off")
MIN_CORES_FOR_ENV_PROCESSES = 4  # on 2 cores the subprocess round trips cost more than they save (bench, (e))


def use_env_processes(choice: str = "auto") -> bool:
    """'on' / 'off' as given; 'auto' -> subprocess envs when the machine has cores to spare for them.

    Either way the envs return the same observations: the choice changes the speed, never the results.
    """
    if choice not in ENV_PROCESS_CHOICES:
        raise ValueError(f"unknown env_processes {choice!r}; choose {', '.join(ENV_PROCESS_CHOICES)}")
    if choice == "auto":
        return (os.cpu_count() or 1) >= MIN_CORES_FOR_ENV_PROCESSES
    return choice == "on"


def cpu_name() -> str:
    """The CPU's model name (Linux), else what platform knows."""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


def machine() -> dict:
    """What a figure was measured on: CPU model and cores, GPU, python, torch, torch threads."""
    gpu = torch.cuda.get_device_name() if torch.cuda.is_available() else None
    return {"machine": platform.machine(), "processor": cpu_name(), "gpu": gpu,
            "cpu_count": os.cpu_count(), "python": platform.python_version(), "torch": torch.__version__,
            "threads": torch.get_num_threads()}
