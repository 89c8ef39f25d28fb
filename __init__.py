"""quad3dof: a MuJoCo digital twin of a 3-DoF gimballed quadrotor test rig.

Subpackages: `twin` (model, loop, AHRS, Gamma, linear model, outputs), `control`
(controllers; python-control is always the top-level `control`), `identification`,
`scenarios` (TOML data and loader).  The CLI is `quad3dof.cli`.

BLAS threads: every matrix here is at most 9 x 9, where OpenBLAS's threads only cost.
On a loaded 2-core machine they made a 2 x 2 `solve_triangular` plus `expm` 25x slower
(3.4 ms against 0.13 ms, measured in one run), and `--jobs` processes multiply them.
Unless the user set it, the thread count is 1; it only takes effect when quad3dof is
imported before numpy (the console script and `python -m quad3dof` do so).
"""

import os as _os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

__version__ = "0.1.0"
