"""The learner's wiring of the entity and local inputs: encoders in the actor and in the critic."""

import pytest
import torch

from marl_gn import keys
from marl_gn.control import train
from marl_gn.control.builders import build_optimizers
from marl_gn.control.trainer import update_step
from marl_gn.modules import EntityEncoder, LocalObservation
from marl_gn.modules import keys as mkeys

G = keys.AGENTS
ENTITY = ["control.policy_obs=entity", "control.critic_obs=entity", "control.entity.size=8"]


def _encoders(module):
    return [m for m in module.modules() if isinstance(m, EntityEncoder)]


@pytest.mark.parametrize("algorithm", ["ddpg", "maddpg", "gn_maddpg"])
def test_a_tiny_training_on_entity_inputs_runs(tiny, tmp_path, algorithm):
    cfg = tiny(
        f"control.algorithm={algorithm}",
        "control.total_frames=150",
        "control.eval.every_frames=150",
        *ENTITY,
    )
    result = train(cfg, tmp_path)
    assert (result.frames, result.updates) == (150, 2)
    assert all(torch.isfinite(torch.tensor(v)) for v in result.final_eval.values())


@pytest.mark.parametrize("algorithm", ["maddpg", "gn_maddpg"])
def test_actor_and_critic_train_their_own_encoders(built, algorithm):
    cfg, algo, batch = built(algorithm, *ENTITY)
    (policy_encoder,) = _encoders(algo.actors[G])
    loss = algo.losses[G]
    (critic_encoder,) = _encoders(loss.value_network)
    assert policy_encoder is not critic_encoder
    assert policy_encoder.out_keys == [(G, mkeys.ENTITY_EMBEDDING)]
    assert critic_encoder.out_keys == [(G, mkeys.CRITIC_ENTITY_EMBEDDING)]
    assert (G, keys.OBSERVATION) not in loss.value_network.in_keys
    assert (G, keys.OBSERVATION) not in algo.policy.in_keys
    optimizers = build_optimizers(cfg, algo)
    in_actor = {id(p) for g in optimizers["actor"].param_groups for p in g["params"]}
    in_critic = {id(p) for g in optimizers["critic"].param_groups for p in g["params"]}
    assert {id(p) for p in policy_encoder.parameters()} <= in_actor - in_critic
    assert {id(p) for p in critic_encoder.parameters()} <= in_critic - in_actor
    before = [[p.clone() for p in e.parameters()] for e in (policy_encoder, critic_encoder)]
    update_step(algo, optimizers, batch.clone(), max_grad_norm=10.0)
    for old, encoder in zip(before, (policy_encoder, critic_encoder), strict=True):
        assert any(not torch.equal(a, b) for a, b in zip(old, encoder.parameters(), strict=True))
    # the encodings are recomputed in the update, never stored
    excluded = algo.replay_exclude()
    assert (G, mkeys.ENTITY_EMBEDDING) in excluded and (G, mkeys.ENTITY_OBSERVATION) in excluded


@pytest.mark.parametrize("algorithm", ["ddpg", "gn_maddpg"])
def test_a_local_critic_reads_the_local_view_whose_size_does_not_grow_with_n(built, algorithm):
    sizes = {}
    for n in (3, 5):
        cfg, algo, batch = built(algorithm, f"env.num_agents={n}", "control.critic_obs=local")
        critic = algo.losses[G].value_network
        assert (G, keys.OBSERVATION) not in critic.in_keys  # from node states and landmarks
        out = critic(batch[:16].clone())
        local = LocalObservation(G, landmarks=3, agents=2)(batch[:16].clone())
        want = local.get((G, mkeys.LOCAL_OBSERVATION))
        assert torch.equal(out.get((G, mkeys.LOCAL_OBSERVATION)), want)
        sizes[n] = out.get((G, mkeys.CRITIC_INPUT)).shape[-1]
        update_step(algo, build_optimizers(cfg, algo), batch.clone(), max_grad_norm=10.0)
    assert sizes[3] == sizes[5]  # (x_i, a_i[, E_i]): the same size at any N


def test_observation_inputs_build_no_encoder(built):
    _, algo, _ = built("maddpg")
    assert not _encoders(algo)
