"""python -m sphale: the command line (sphale.cli)."""
from .cli import main

raise SystemExit(main())
