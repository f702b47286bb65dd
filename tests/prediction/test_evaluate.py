"""Action prediction's metrics against a hand count on a tiny input."""

import pytest
import torch

from marl_gn.prediction.evaluate import action_metrics

# mpe2 actions [no-op, left, right, down, up]; one episode, 2 steps, 2 agents
PREDICTED = torch.tensor(
    [
        [[0.0, 0.9, 0.1, 0.0, 0.0], [5.0, 0.0, 0.0, 0.3, 0.1]],  # left; no-op, then down
        [[0.0, 0.1, 0.2, 0.3, 0.8], [0.0, 0.6, 0.2, 0.0, 0.0]],  # up; left
    ]
).unsqueeze(0)
EXPERT = torch.tensor(
    [
        [[0.0, 1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0, 0.0]],  # left; down
        [[0.0, 0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 1.0, 0.0, 0.0]],  # up; right
    ]
).unsqueeze(0)


class _Replay:
    """A predictor that predicts its input and counts the hidden graph it is handed."""

    def __init__(self):
        self.hidden = []

    def __call__(self, x, hidden):
        self.hidden.append(hidden)
        return x, len(self.hidden)


def test_direction_agreement_is_the_fraction_of_agent_steps_with_the_expert_s_direction():
    # agree: left = left, down = down (the prediction's larger no-op is not a direction),
    # up = up; disagree: left against right. 3 of 4 agent-steps.
    predictor = _Replay()
    out = action_metrics(predictor, PREDICTED, EXPERT)
    assert out["direction_agreement"] == pytest.approx(0.75)
    assert predictor.hidden == [None, 1]  # teacher forced, the hidden graph carried on
    assert out["action_mse"] == pytest.approx(float((PREDICTED - EXPERT).square().sum()) / 20)
    mean = EXPERT.reshape(4, 5).mean(0)  # the best constant: the expert's mean action
    assert out["mean_action_mse"] == pytest.approx(
        float((EXPERT.reshape(4, 5) - mean).square().mean())
    )


def _one_hot(*directions):
    """Expert actions of 2 steps of 2 agents, each a move: 1 left, 2 right, 3 down, 4 up."""
    return torch.eye(5)[list(directions)].reshape(1, 2, 2, 5)


@pytest.mark.parametrize(
    ("expert", "expected"),
    [(_one_hot(1, 3, 4, 1), 1.0), (_one_hot(2, 1, 3, 4), 0.0), (_one_hot(1, 4, 4, 2), 0.5)],
)
def test_direction_agreement_counts_every_agent_step_once(expert, expected):
    assert action_metrics(_Replay(), PREDICTED, expert)["direction_agreement"] == expected
