"""Test-wide settings: quick notebooks, and thread counts that suit a 2-core machine."""

import os

os.environ.setdefault("LAMBERT_QUICK", "1")  # notebooks run their short form under pytest --nbval-lax
for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, str(min(2, os.cpu_count() or 1)))

import torch  # noqa: E402  (after the thread variables, which torch reads at import)

torch.set_num_threads(min(2, os.cpu_count() or 1))
