"""quad3dof: a MuJoCo digital twin of a 3-DoF gimballed quadrotor test rig.

Subpackages: `twin` (model, loop, AHRS, Gamma, linear model, outputs), `control`
(controllers; python-control is always the top-level `control`), `identification`,
`scenarios` (TOML data and loader).  The CLI is `quad3dof.cli`.
"""

__version__ = "0.1.0"
