"""Controller design in the report's transformed coordinates (§2.3.3).

:mod:`form` recognizes a plant in perturbed controllable canonical form, :mod:`gain`
chooses K and the Lyapunov matrix P̄, :mod:`bound` builds the bounding function φ_Δ of the
mismatch Δ, :mod:`verify` re-checks it on samples, :mod:`printer` writes expressions in the
spec language and :mod:`damping` puts the nonlinear-damping controller together.
"""
