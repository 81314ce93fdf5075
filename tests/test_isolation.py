"""The suite runs as a new user would: in a home of its own (conftest.py), and CI in a new empty one (.ci/run)."""

import os
import pwd
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_tests_run_in_a_temporary_home_and_no_variable_points_outside_it():
    home = Path.home()
    assert home != Path(pwd.getpwuid(os.getuid()).pw_dir)  # never the user's own
    assert home.parent == Path(tempfile.gettempdir()) and home.name.startswith("lambert-tests-home-")
    leaks = [v for v in os.environ if v.startswith(("XDG_", "JUPYTER_")) or v in ("MPLCONFIGDIR", "IPYTHONDIR")]
    assert not leaks, f"{leaks} would point matplotlib, Jupyter or Ray outside the tests' home"


def test_ci_runs_the_test_command_in_a_new_empty_home():
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    made = ci.index('home=$(mktemp -d)')
    exported = ci.index('export HOME="$home"')
    run = next(i for i, line in enumerate(ci) if line.startswith('bash -euo pipefail -c "$cmd"'))
    assert made < exported < run
    assert any("unset" in line and "XDG_" in line and "MPLCONFIGDIR" in line for line in ci[made:exported])
