"""Simulation engines: batched fixed-step RK4 (numba / numpy), the solve_ivp reference,
bounded disturbance signals."""
