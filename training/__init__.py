"""Training entry points (``python -m training.train``).

Thin wrappers: options are parsed here with tyro and the work is done by
:mod:`swarm_patrol.training`. See docs/training.md.
"""
