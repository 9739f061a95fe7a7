"""One module per certificate kind of the ``lyapunov`` check, each returning a CheckResult."""
