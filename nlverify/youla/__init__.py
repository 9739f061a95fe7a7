"""The λ feasibility program for the Youla-parametrized controller (docs/lambda-program.md).

Stable coprime factors of a nominal loop (:mod:`.factors`), H∞ norms of the Youla basis
(:mod:`.hinf`), the data signals ξ, η₁, η₂(λ) (:mod:`.signals`), the convex–concave
procedure (:mod:`.program`) and the closed loop under C(λ) (:mod:`.loop`).
"""
