"""Test-wide settings: quick notebooks, and one thread per process.

Tests, their subprocesses and the notebook kernels run tiny batches, where a second thread buys nothing, and two
processes with two spinning threads each on two cores slow each other down many times over.
"""

import os

os.environ.setdefault("LAMBERT_QUICK", "1")  # notebooks run their short form under pytest --nbval-lax
for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")  # inherited by subprocesses and notebook kernels

import torch  # noqa: E402  (after the thread variables, which torch reads at import)

torch.set_num_threads(int(os.environ["OMP_NUM_THREADS"]))
