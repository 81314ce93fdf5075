"""Test-wide settings: a home and a temporary directory of the tests' own, quick notebooks, one thread per process.

Nothing under the user's home is read or written by a test: HOME is a new empty directory for each test process
(subprocesses and notebook kernels inherit it), and the variables that would point elsewhere (XDG_*, MPLCONFIGDIR,
JUPYTER_*, IPYTHONDIR) are unset so that matplotlib's, Jupyter's and Ray's files follow it there.

Nothing a test writes outlives the test run: the first pytest process (xdist's controller, or a plain run) makes one
directory, points TMPDIR at it for itself, its workers, their subprocesses and the notebook kernels, and removes it
at exit. The kernels need it most: nbval stops each one with SIGKILL, so the temporary runs a quick notebook removes
at exit (notebook.py) would stay behind in the system's temporary directory, some 100 MB a test run.

Tests, their subprocesses and the notebook kernels run tiny batches, where a second thread buys nothing, and two
processes with two spinning threads each on two cores slow each other down many times over.
"""

import atexit
import os
import shutil
import tempfile

if "LAMBERT_TESTS_TMP" not in os.environ:  # the first pytest process of the run; its workers inherit these
    os.environ["LAMBERT_TESTS_SYSTEM_TMP"] = tempfile.gettempdir()  # for paths that must stay short (Ray's sockets)
    os.environ["LAMBERT_TESTS_TMP"] = tempfile.mkdtemp(prefix="lambert-tests-")
    atexit.register(shutil.rmtree, os.environ["LAMBERT_TESTS_TMP"], ignore_errors=True)
os.environ["TMPDIR"] = os.environ["LAMBERT_TESTS_TMP"]
tempfile.tempdir = None  # gettempdir() reads TMPDIR anew
HOME = tempfile.mkdtemp(prefix="home-")
os.environ["HOME"] = HOME
for var in [v for v in os.environ if v.startswith(("XDG_", "JUPYTER_"))] + ["MPLCONFIGDIR", "IPYTHONDIR"]:
    os.environ.pop(var, None)

os.environ.setdefault("LAMBERT_QUICK", "1")  # notebooks run their short form under pytest --nbval-lax
for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")  # inherited by subprocesses and notebook kernels

import torch  # noqa: E402  (after the thread variables, which torch reads at import)

torch.set_num_threads(int(os.environ["OMP_NUM_THREADS"]))
