"""Sweeps: one recipe over a grid of overrides times seeds, through Hydra's multirun launchers.

* :mod:`~marl_gn.sweep.plan`: read and validate a sweep (:func:`plan_sweep`, :class:`SweepPlan`);
* :mod:`~marl_gn.sweep.launch`: the Hydra side (command line, config, launch, the job function);
* :mod:`~marl_gn.sweep.job`: one job, the recipe's command in this process;
* :mod:`~marl_gn.sweep.summary`: final metrics per point, mean and 95% interval over seeds;
* :mod:`~marl_gn.sweep.run`: :func:`run_sweep`, the whole of it (``marl-gn sweep``).

Imports point down only: ``run`` -> ``launch`` -> ``job`` -> ``plan``; ``summary`` -> ``plan``.
This package imports nothing at import time, so that ``marl-gn sweep --help`` stays fast.
"""
