"""`python -m lambert_tutorial` is the `lambert-tutorial` console script."""

from lambert_tutorial.cli import main

raise SystemExit(main())
