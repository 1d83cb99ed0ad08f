"""Training entry points (``python -m training.train``, ``training.export``, ...).

Thin wrappers: options are parsed here with tyro and the work is done by
:mod:`swarm_patrol.train`. Named recipes live in ``training/recipes/``; see
docs/training.md.
"""
