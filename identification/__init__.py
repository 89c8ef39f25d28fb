"""Identification of the Gamma model from twin runs and rig logs (see the identification issue).

Readers, the trust-region-reflective fit and TCACS land here; the twin's analytic Gamma
(the fit's known truth) is `quad3dof.twin.linear.rig_gamma`.
"""
