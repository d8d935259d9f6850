"""Visualization: matplotlib figures drawn from results, and Rerun logging of rollouts."""
