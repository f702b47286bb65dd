"""The keys contract of a learner: every key that an actor, a critic or a loss reads is one that a
replayed transition holds, checked when the learner is built.

The modules declare what they read and write (TensorDict modules' ``in_keys`` / ``out_keys``, the
critic views' :meth:`~marl_gn.modules.CriticInput.in_keys`, a loss's ``tensor_keys``). A replayed
transition holds what the environment writes (its specs), the GN hidden graph that the
trainer's primer adds, and what the collector's policy writes, less what the replay buffer
drops (:meth:`~marl_gn.control.learner.MultiAgentDDPG.replay_exclude`). :func:`check_keys`
compares the two sides for the critic's input at ``t``, its target at ``t + 1`` (after the target
actors wrote their actions there), the actor's input and the loss's reward and done flags, and
names the first key that is missing and the module that wanted it, instead of a ``KeyError``
deep in the first update.
"""

from __future__ import annotations

from tensordict.nn import TensorDictModuleBase, TensorDictSequential

from marl_gn import keys
from marl_gn.modules import CriticView


def replayed_keys(algo, env) -> tuple[set, set]:
    """The keys of a replayed transition at ``t`` and under ``"next"`` (``t + 1``).

    Args:
        algo (MultiAgentDDPG): The learner (its collector policy and embedding).
        env (EnvBase): The training environment (its specs are read, no step is taken).

    Returns:
        (set, set): Nested keys at the root and under ``"next"``, as leaf tuples.
    """
    fake = env.fake_tensordict()
    now = {_tuple(k) for k in fake.exclude(keys.NEXT).keys(True, True)}
    nxt = {_tuple(k) for k in fake.get(keys.NEXT).keys(True, True)}
    written = [_tuple(k) for k in algo.collector_policy.out_keys]
    if algo.embedding is not None:  # the recurrent hidden graph: the primer's (build_training)
        carried = [_tuple(k) for k in algo.embedding.in_keys]
        written += [k for k in carried if (keys.NEXT, *k) in map(_tuple, algo.embedding.out_keys)]
        written += [(keys.NEXT, *k) for k in carried if k in written]
    now |= {k for k in written if k[0] != keys.NEXT}
    nxt |= {k[1:] for k in written if k[0] == keys.NEXT}
    dropped = {_tuple(k) for k in algo.replay_exclude()}
    now -= dropped
    nxt -= {k[1:] for k in dropped if k[0] == keys.NEXT}
    return now, nxt


def check_keys(algo, env) -> None:
    """Check that every group's actor, critic and loss read keys a replayed transition holds.

    Raises:
        ValueError: Naming the group, the module, the key and the keys that are there.
    """
    now, nxt = replayed_keys(algo, env)
    written = {
        g: {_tuple(k) for k in loss.actor_network.out_keys} for g, loss in algo.losses.items()
    }
    every_target = set().union(*written.values())  # what the target actors write at t + 1
    for g, loss in algo.losses.items():
        at_next = nxt | (every_target if algo.cross_group_targets else written[g])
        checks = [
            (f"the actor of group {g!r}", loss.actor_network, now, "a replayed transition"),
            (
                f"the target actor of group {g!r}",
                loss.actor_network,
                nxt,
                'a replayed transition\'s "next"',
            ),
            (f"the critic of group {g!r}", loss.value_network, now, "a replayed transition"),
            (
                f"the critic target of group {g!r}",
                loss.value_network,
                at_next,
                'a replayed transition\'s "next" (with the target actions)',
            ),
        ]
        for what, module, held, where in checks:
            for key in map(_tuple, module.in_keys):
                if key not in held:
                    _missing(what, _reader(module, key), key, where, held)
        for name in ("reward", "done", "terminated"):
            key = _tuple(getattr(loss.tensor_keys, name))
            if key not in nxt:
                _missing(f"the loss of group {g!r}", f"its {name} key", key, '"next"', nxt)


def _tuple(key) -> tuple:
    return key if isinstance(key, tuple) else (key,)


def _reader(module: TensorDictModuleBase, key: tuple) -> str:
    """The innermost module of ``module`` that reads ``key`` first, in words."""
    if isinstance(module, TensorDictSequential):
        for sub in module.module:
            if key in map(_tuple, sub.in_keys):
                return _reader(sub, key)
    if isinstance(module, CriticView):
        return f"its critic view {module.view!r}"
    return f"its {type(module).__name__}"


def _missing(what: str, reader: str, key: tuple, where: str, held: set) -> None:
    group = [k for k in sorted(held, key=str) if k[0] == key[0]] or sorted(held, key=str)
    raise ValueError(
        f"{what}: {reader} reads {key!r}, which {where} does not hold; nothing writes it "
        f"(there: {', '.join(map(repr, group))})"
    )
