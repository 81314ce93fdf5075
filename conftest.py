"""Test-wide settings: a home of the tests' own, quick notebooks, and one thread per process.

Nothing under the user's home is read or written by a test: HOME is a new empty directory for the whole test run
(subprocesses and notebook kernels inherit it), and the variables that would point elsewhere (XDG_*, MPLCONFIGDIR,
JUPYTER_*, IPYTHONDIR) are unset so that matplotlib's, Jupyter's and Ray's files follow it there.

Tests, their subprocesses and the notebook kernels run tiny batches, where a second thread buys nothing, and two
processes with two spinning threads each on two cores slow each other down many times over.
"""

import atexit
import os
import shutil
import tempfile

HOME = tempfile.mkdtemp(prefix="lambert-tests-home-")
atexit.register(shutil.rmtree, HOME, ignore_errors=True)
os.environ["HOME"] = HOME
for var in [v for v in os.environ if v.startswith(("XDG_", "JUPYTER_"))] + ["MPLCONFIGDIR", "IPYTHONDIR"]:
    os.environ.pop(var, None)

os.environ.setdefault("LAMBERT_QUICK", "1")  # notebooks run their short form under pytest --nbval-lax
for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")  # inherited by subprocesses and notebook kernels

import torch  # noqa: E402  (after the thread variables, which torch reads at import)

torch.set_num_threads(int(os.environ["OMP_NUM_THREADS"]))
