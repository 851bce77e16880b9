"""Reproductions of the paper's experiments and larger evaluations."""
