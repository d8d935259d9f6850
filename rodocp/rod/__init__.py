"""Symbolic Kirchhoff rod with Rucker–Webster tendon loads, shooting discretization, solvers."""
