"""The algorithms of the DDPG family, one declaration each: what the code asks of an algorithm.

DDPG, MADDPG and the paper's GN-MADDPG are one algorithm with three critic views (DESIGN.md): an
:class:`Algorithm` declares the view its critics use and the capabilities that follow from it
(an embedding with a hidden state, a compilable loss, the actor updates it accepts). The recipe's
``control.algorithm`` is a name of :data:`ALGORITHMS`; the config checks, the builders, the
trainer, the policy loader and the pipeline ask the declaration (``spec.has_embedding``), never
the name. How the targets combine over groups follows from the view: a critic that reads other
groups' actions gets every group's target action at ``t + 1``
(:attr:`marl_gn.modules.CriticInput.reads_other_groups`).

Adding an algorithm is one declaration here plus its critic view in
:mod:`marl_gn.modules.critic` (:func:`~marl_gn.modules.register_critic_view`), both registered
before the recipe is loaded.

Example:
    >>> ALGORITHMS["gn_maddpg"].has_embedding, ALGORITHMS["maddpg"].critic_view
    (True, 'maddpg')
    >>> algorithm_spec("iddpg")
    Traceback (most recent call last):
    ...
    KeyError: "unknown algorithm 'iddpg' (allowed: ddpg, gn_maddpg, maddpg)"
"""

from __future__ import annotations

from dataclasses import dataclass

from marl_gn.config.registry import Registry

ACTOR_UPDATE_NAMES = ("own", "joint")
"""``control.actor_update``: openai/maddpg's (``own``) and TorchRL's (``joint``) actor loss."""


@dataclass(frozen=True)
class Algorithm:
    """One algorithm of the DDPG family, declared by what its parts can do.

    Args:
        name (str): The ``control.algorithm`` name.
        critic_view (str): The critic view of every group, a name of
            :data:`marl_gn.modules.CRITIC_VIEWS`.
        summary (str): One line for docs and listings.
        has_embedding (bool, default False): The learner holds a GN embedding E of every agent
            (``control.embedding``): its checks apply, the policy may read E, and the replay
            buffer keeps the GN hidden graphs of ``t - 1`` and ``t`` (:attr:`hidden_state`).
        compilable (bool, default True): ``control.compile`` is offered.
        actor_updates (tuple[str, ...], default ("own", "joint")): The ``control.actor_update``
            values it accepts.

    Raises:
        ValueError: An empty name or view, or an unknown actor update.
    """

    name: str
    critic_view: str
    summary: str
    has_embedding: bool = False
    compilable: bool = True
    actor_updates: tuple[str, ...] = ACTOR_UPDATE_NAMES

    def __post_init__(self) -> None:
        if not self.name or not self.critic_view:
            raise ValueError(f"algorithm: name and critic_view are required, got {self!r}")
        unknown = sorted(set(self.actor_updates) - set(ACTOR_UPDATE_NAMES))
        if unknown or not self.actor_updates:
            raise ValueError(
                f"algorithm {self.name!r}: actor_updates {self.actor_updates!r} must be a "
                f"non-empty subset of {ACTOR_UPDATE_NAMES}"
            )

    @property
    def hidden_state(self) -> bool:
        """Whether the learner keeps a recurrent hidden state (the GN module's hidden graph
        ``h^{t-1}``, paper Fig. 2): the same as :attr:`has_embedding`, the embedding being
        recurrent."""
        return self.has_embedding


ALGORITHMS: Registry[Algorithm] = Registry("algorithm")
"""Every algorithm by name: the allowed values of ``control.algorithm``."""


def register_algorithm(spec: Algorithm) -> Algorithm:
    """Add ``spec`` to :data:`ALGORITHMS` (its critic view is checked when a learner is built).

    Raises:
        KeyError: The name is registered already.
    """
    return ALGORITHMS.register(spec.name, spec)


def algorithm_spec(name: str) -> Algorithm:
    """The declaration of ``name``.

    Raises:
        KeyError: Naming the unknown algorithm and the registered ones.
    """
    return ALGORITHMS.get_or_raise(name)


register_algorithm(
    Algorithm("ddpg", critic_view="ddpg", summary="independent learners: Q_i(o_i, a_i)")
)
register_algorithm(
    Algorithm(
        "maddpg",
        critic_view="maddpg",
        summary="centralized critics: Q_i(o_1..o_N, a_1..a_N) (openai/maddpg)",
    )
)
register_algorithm(
    Algorithm(
        "gn_maddpg",
        critic_view="gn_maddpg",
        summary="the paper's critic: Q_i(o_i, a_i, E_i), E from a GN module over all agents",
        has_embedding=True,
        # the compiled loss gave the GN module another gradient than the eager one
        compilable=False,
    )
)
