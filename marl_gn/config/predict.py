"""Recipe section ``predict``: GN prediction tasks (``marl-gn predict``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from marl_gn.config.fields import setting


@dataclass
class PredictModelConfig:
    """The prediction model (paper section 4.1 and Fig. 2; section 5.3 for the baselines)."""

    name: Literal["gn", "in", "mlp"] = "gn"
    """``gn``: recurrent GN module of Fig. 2; ``in``: Interaction Network; ``mlp``: MLP baseline."""
    hidden_size: int = setting(8, ge=1)
    """Hidden width of every MLP (paper: 8, after a coarse grid search)."""
    num_layers: int = setting(2, ge=1)
    """Linear layers in each MLP (update functions, encoder, decoder)."""
    message_passing_steps: int = setting(1, ge=1)
    """Message-passing steps of the GN module per time step."""
    aggregation: Literal["sum", "mean", "max"] = "sum"
    """Aggregation of incoming edges of the GN module (rho e->v)."""
    edge_features: bool = False
    """Give the graph models edge attributes from the agents' positions: sender relative to
    receiver and distance (not for ``mlp``; the paper's models have no edge attributes)."""


@dataclass
class PredictConfig:
    """Prediction: next state from (state, action), or the expert's action from the state."""

    target: Literal["state", "action"] = "state"
    """``state``: predict s_{t+1} from (s_t, a_t); ``action``: predict the expert's a_t from s_t."""
    inputs: Literal["node_state", "observation"] = "node_state"
    """Node features of action prediction: the 4 numbers [vx, vy, x, y] (paper) or the whole
    observation of each agent (which also holds the landmarks)."""
    model: PredictModelConfig = field(default_factory=PredictModelConfig)
    """The model."""
    policy: Literal["random", "greedy", "checkpoint"] = "random"
    """Policy that generates the trajectories: ``random``; the scripted ``greedy`` expert; or
    ``checkpoint``, the deterministic policy of the trained control run in ``expert`` (the
    paper's expert of action prediction is a MADDPG policy)."""
    expert: str | None = None
    """A ``marl-gn train`` run folder (any algorithm; the same task, N and observation and
    action sizes), for ``policy: checkpoint``."""
    iterations: int = setting(100_000, ge=1)
    """Gradient steps (paper: 100,000)."""
    batch_size: int = setting(200, ge=1)
    """Windows per gradient step (paper: 200)."""
    window: int = setting(1, ge=1)
    """Consecutive steps per window; the GN module's hidden graph is carried through them."""
    train_protocol: Literal["one_step", "given_velocity", "recursive"] = "one_step"
    """Rollout protocol of the state-prediction loss over each window: ``one_step`` (teacher
    forcing, the paper), ``given_velocity``, or ``recursive`` (the model's own predictions are fed
    back and the loss is backpropagated through them)."""
    lr: float = setting(1e-3, gt=0)
    """Adam learning rate (paper: 0.001)."""
    grad_clip: float | None = setting(None, gt=0)
    """Clip the gradient norm to this value; null for no clipping."""
    refresh_every: int = setting(100, ge=1)
    """Collect fresh trajectories every this many iterations (paper: 100)."""
    episodes_per_refresh: int = setting(16, ge=1)
    """Episodes collected at each refresh, stepped together (``env.num_envs`` is not used)."""
    eval_episodes: int = setting(32, ge=1)
    """Held-out episodes for evaluation, generated from ``eval_seed``."""
    eval_seed: int = setting(1_000_003, ge=0)
    """Seed of the held-out episodes (never used for training data)."""
    horizon: int = setting(100, ge=1)
    """Steps of the recursive rollouts in evaluation (paper: 100); episodes are this long."""
    eval_every: int = setting(1000, ge=1)
    """Evaluate (one-step and 20-step errors) every this many iterations."""
    log_every: int = setting(100, ge=1)
    """Log the training loss every this many iterations."""
    checkpoint_every: int = setting(5000, ge=1)
    """Write ``predictor.pt`` and the run's whole state, ``predict_checkpoint.pt`` (what
    ``marl-gn predict --resume`` continues from), every this many iterations; also at the last
    iteration and when SIGINT or SIGTERM stops the run."""
    progress: bool = True
    """Show a progress bar."""
