"""The spec expression language: a whitelisted parser to sympy, and compilation to numpy."""
