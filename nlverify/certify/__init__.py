"""Certificates that prove: Lyapunov equations and LMIs, SOS programs, contraction, each
re-verified exactly; one module per kind in ``kinds/``, declared in ``registry.py``."""
