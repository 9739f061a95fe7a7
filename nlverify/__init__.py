"""nlverify: analysis and verification of nonlinear feedback systems."""

__version__ = "0.1.0"
