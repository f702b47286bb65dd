"""marl_gn: multi-agent reinforcement learning with Graph Networks on TorchRL.

The package is layered (see ``docs/index.md``): ``marl_gn.graph`` holds the Graph Network models
(tensors in, tensors out), ``marl_gn.envs`` the Multi-agent Particle Environment tasks as TorchRL
environments, ``marl_gn.config`` the typed recipe schema, ``marl_gn.control`` and
``marl_gn.prediction`` the learning, and ``marl_gn.cli`` the ``marl-gn`` command.

A trained policy to take away (``marl_gn.control.export``, imported on first use so that
``import marl_gn`` stays light):

- :func:`load_policy`: a run folder's, its checkpoint's or an exported file's policy as a
  TensorDict module, at any N its inputs allow;
- :func:`policy_env`: a TorchRL environment of the policy's task to run it in;
- :func:`export_policy`: the policy as one file (``marl-gn export RUN OUT``).
"""

__version__ = "0.1.0"

__all__ = ["__version__", "export_policy", "load_policy", "policy_env"]

_EXPORTS = {"export_policy", "load_policy", "policy_env"}


def __getattr__(name: str):
    if name in _EXPORTS:
        from marl_gn.control import export

        return getattr(export, name)
    raise AttributeError(f"module 'marl_gn' has no attribute {name!r}")
