"""Analysis of finished runs: curves over seeds, bootstrap statistics, plots (``marl-gn plot``).

* :mod:`~marl_gn.analysis.grouping`: find run folders, load them, group them by recipe keys;
* :mod:`~marl_gn.analysis.curves`: learning curves and prediction-error curves over seeds;
* :mod:`~marl_gn.analysis.against`: final values and training costs against a recipe key (N);
* :mod:`~marl_gn.analysis.stats`: mean over seeds with a percentile-bootstrap interval;
* :mod:`~marl_gn.analysis.plots`: the figures.
"""
