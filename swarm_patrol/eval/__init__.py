"""The evaluation protocol of docs/design.md section 9 (paper sec. 4) as library code.

One module per responsibility; the thin ``evaluation/`` entry points parse the settings
of :mod:`swarm_patrol.eval.args` with tyro and call a suite:

* :mod:`~swarm_patrol.eval.args`: the suites' settings dataclasses and ``--quick``.
* :mod:`~swarm_patrol.eval.policies`: policy specs (baseline names, checkpoint paths) and
  the environment config a policy is flown in.
* :mod:`~swarm_patrol.eval.rollout`: episodes, one at a time or E stepped together.
* :mod:`~swarm_patrol.eval.runner`: running tasks in processes or on Ray, and the command
  line wrapper.
* :mod:`~swarm_patrol.eval.static`, :mod:`~swarm_patrol.eval.patrol`,
  :mod:`~swarm_patrol.eval.swarm`: the three suites (paper Table 1, Fig. 7, swarm sizes).
* :mod:`~swarm_patrol.eval.figures` and :mod:`~swarm_patrol.eval.texts`: the reports'
  drawing helpers and prose.
* :mod:`~swarm_patrol.eval.mapsets` and :mod:`~swarm_patrol.eval.by_family`: the maps a
  suite flies (``--families``, ``--map-dir``) and the figures per family.

Maps are ``random_relevance_map(map_shape, seed)`` for the first M seeds of the test (or
validation) split of :mod:`swarm_patrol.seeds`, or those seeds' maps of each of
``--families`` and the files of ``--map-dir`` (docs/maps.md). Start states are drawn from
``default_rng([seed, map_seed, run])``, so every policy starts from the same states.
Nothing here imports torch or matplotlib until a checkpoint is loaded or a figure drawn.
"""
