"""The benchmark's protocol, apart from the agents that compete in it: what a method is scored on, and how.

- :mod:`~agents.protocol.references`: score version 1's references, per suite task and test day
  (dark signals, the best known plan, every shipped causal policy);
- :mod:`~agents.protocol.score`: score version 1, against those references;
- :mod:`~agents.protocol.stochastic_plan`: score version 2's references, the demand-knowing
  stochastic plan on the grid of (test day, draw) cases;
- :mod:`~agents.protocol.grid_score`: score version 2, against the stochastic plan and the frozen
  protocol (docs/protocol.md);
- :mod:`~agents.protocol.leaderboard`: score version 1's submissions, checked, and its leaderboard;
- :mod:`~agents.protocol.grid_leaderboard`: score version 2's;
- :mod:`~agents.protocol.fanout`: the references' days run serially or as Ray tasks.

The shipped data lie beside the code, in :data:`DATA_DIR`: ``data/references/`` (score version
1's references, ``<task>.json`` and ``<task>_plan.npz``), ``data/grid/`` (score version 2's grid
references, the same two files a task, and the frozen protocol ``protocol.json``),
``data/submissions/`` (``<policy>.json``: the shipped agents' score-1 submissions) and
``data/submissions_v2/`` (their score-2 submissions).

The tasks are the env's (:mod:`ramp_env.suite`). The protocol depends on the env, the baselines and
the harness (:mod:`agents.rollout`, :mod:`agents.actors`, :mod:`agents.registry`,
:mod:`agents.evaluation`, :mod:`agents.statistics`, :mod:`agents.results`, :mod:`agents.seeds`,
:mod:`agents.files`), never on our agents (:mod:`agents.training`, :mod:`agents.shared_policy`,
:mod:`agents.residual`, :mod:`agents.distill`, :mod:`agents.shipped_agents`, the models in
``agents/models/``): it runs them by name through the harness's policy registry
(:func:`agents.registry.agent_kinds`), as it would any outside method (tests/test_imports.py checks it).
"""

from pathlib import Path

#: The protocol's shipped data: the references of both score versions and the submissions.
DATA_DIR = Path(__file__).resolve().parent / "data"
