"""marl_gn: multi-agent reinforcement learning with Graph Networks on TorchRL.

The package is layered (see ``docs/index.md``): ``marl_gn.graph`` holds the Graph Network models
(tensors in, tensors out), ``marl_gn.envs`` the Multi-agent Particle Environment tasks as TorchRL
environments, ``marl_gn.config`` the typed recipe schema, and ``marl_gn.cli`` the ``marl-gn``
command.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
