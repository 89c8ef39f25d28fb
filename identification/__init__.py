"""Identification: rig logs read into one log type, the Gamma model fitted to them (the
paper's NLS-TRR, compiled), parameter files, and the twin-against-rig comparison.

The twin's analytic Gamma (the fit's known truth on its own runs) is
`quad3dof.twin.linear.rig_gamma`.
"""
