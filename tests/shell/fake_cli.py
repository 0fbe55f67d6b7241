"""`sphale` with the fake solver: ``python tests/shell/fake_cli.py run fake --out DIR``."""
import sys
from pathlib import Path

import fake_solver  # noqa: E402  (this folder is sys.path[0])

from sphale.cases import register_case
from sphale.cli import main

register_case("fake", fake_solver, toml=Path(__file__).with_name("fake.toml"))

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:], solver_cls=fake_solver.Solver))
