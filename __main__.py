"""`python -m quad3dof`."""

import sys

from quad3dof.cli import main

sys.exit(main())
