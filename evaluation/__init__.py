"""Evaluation entry points: ``python -m evaluation.X`` (or ``python evaluation/X.py``) for
X = static, patrol, swarm (the suites), main (the quick reproduction), compare (the
results page) and benchmark.

Thin wrappers: options are parsed here with tyro and the work is done by
:mod:`swarm_patrol.eval`. See docs/evaluation.md.
"""
