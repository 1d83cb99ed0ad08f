"""Evaluation entry points (``python -m evaluation.static|patrol|swarm``).

Thin wrappers: options are parsed here with tyro and the work is done by
:mod:`swarm_patrol.experiments`. See docs/evaluation.md.
"""
