"""Analysis of finished runs: curves over seeds, bootstrap statistics, plots (``marl-gn plot``).

* :mod:`~marl_gn.analysis.grouping`: find run folders, load them, group them by recipe keys;
* :mod:`~marl_gn.analysis.curves`: learning curves and prediction-error curves over seeds;
* :mod:`~marl_gn.analysis.against`: final values and training costs against a recipe key (N);
* :mod:`~marl_gn.analysis.stats`: mean over seeds with a percentile-bootstrap interval;
* :mod:`~marl_gn.analysis.plots`: the figures;
* :mod:`~marl_gn.analysis.dashboards`: the same figures as a W&B workspace and report
  (``marl-gn dashboard``): :func:`~marl_gn.analysis.dashboards.dashboard_spec` describes them
  (:class:`~marl_gn.analysis.dashboards.Dashboard`, ``Section``, ``Panel``; the sections
  :func:`~marl_gn.analysis.dashboards.paper_sections`), ``build_workspace`` and ``build_report``
  make the ``wandb_workspaces`` objects (the ``dashboard`` extra), ``workspace_viewspec`` the
  view W&B stores, ``write_dashboard`` the JSON file.
"""
