"""Recipe settings of ``marl-gn train`` and ``evaluate``: the DDPG family (``marl_gn.control``).

Defaults follow openai/maddpg for MPE: Adam lr 1e-2, gamma 0.95, batch 1024, tau 0.01, two hidden
layers of 64, 1e-3 times the actors' squared pre-activation added to their loss, one update every
100 environment steps after 1024 * 25 warm-up steps, a replay buffer of 1e6 transitions and
gradient clipping at 0.5. A *frame* is one step of one environment
(all agents); ``updates_per_batch / frames_per_batch`` is the number of gradient updates per
frame, which the run logs as ``train/updates_per_frame``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from marl_gn.config.algorithms import ALGORITHMS
from marl_gn.config.fields import setting
from marl_gn.config.model import ModelConfig


@dataclass
class NetworkConfig:
    """Sizes of the actor and critic MLPs (every agent, every group)."""

    num_cells: int = setting(64, ge=1)
    """Width of each hidden layer."""
    depth: int = setting(2, ge=1)
    """Number of hidden layers."""
    layer_norm: bool = False
    """A ``LayerNorm`` after every hidden ``Linear``, before its activation, in every actor and
    critic MLP (TorchRL ``MLP``'s ``norm_class``)."""


@dataclass
class PretrainConfig:
    """Train the GN module by prediction first, in the same run folder (the paper's pipeline).

    ``marl-gn train`` then runs up to three stages: ``RUN_DIR/expert`` (a control run whose
    policy is the expert of action prediction, when ``expert`` is set), ``RUN_DIR/pretrain`` (the
    prediction run, whose ``predictor.pt`` becomes the embedding), then the control run itself,
    with the embedding ``frozen`` (the paper) or ``finetune``. Each stage gets this recipe's
    ``seed``, ``env.task``, ``env.num_agents``, ``env.backend`` and ``env.task_kwargs``."""

    recipe: str | None = None
    """A prediction recipe (name or file, e.g. ``predict_state_gn``); null for no pretraining."""
    overrides: list[str] = field(default_factory=list)
    """``key=value`` overrides of the prediction recipe (``predict.iterations=3000``)."""
    expert: str | None = None
    """A control recipe trained first; its policy generates the prediction data
    (``predict.policy: checkpoint``), as the paper's MADDPG expert. Null: the prediction recipe's
    own data policy."""
    expert_overrides: list[str] = field(default_factory=list)
    """``key=value`` overrides of the expert's recipe (``control.total_frames=150000``)."""


@dataclass
class CurriculumConfig:
    """Train another control recipe first, in ``RUN_DIR/curriculum``, and start this run from its
    learner (``init_from`` that folder): a curriculum over N in one run folder (EPC, Long et al.
    2020; Agarwal et al. 2019). The stage's recipe may name a curriculum of its own, so N = 3 ->
    6 -> 10 -> 30 is one chain of recipes, each stage a folder inside the next
    (``RUN_DIR/curriculum/curriculum/...``). The stage gets this recipe's ``seed``, ``threads``,
    ``device``, ``logger.console`` and ``control.checkpoint.save_buffer``; its own N, world and
    schedule are its recipe's. A finished stage (``stage.yaml``) is skipped on ``--resume``, an
    unfinished one resumes from its checkpoint."""

    recipe: str | None = None
    """A control recipe (name or file) trained first; null: no curriculum stage."""
    overrides: list[str] = field(default_factory=list)
    """``key=value`` overrides of the stage's recipe (``control.total_frames=50000``)."""


@dataclass
class EmbeddingConfig:
    """The GN embedding E of ``algorithm: gn_maddpg`` (paper section 4.1)."""

    mode: Literal["joint", "frozen", "finetune"] = "joint"
    """``joint``: a new GN module trained through the critic loss (plus ``aux_weight``);
    ``frozen``: loaded from ``checkpoint`` and kept fixed (the paper); ``finetune``: loaded, then
    trained through the critic loss."""
    checkpoint: str | None = None
    """Predictor checkpoint (written by ``marl-gn predict``) holding a ``gn`` model on node states,
    for ``frozen`` and ``finetune``."""
    inputs: Literal["node_state", "node_state_action"] | None = None
    """What the GN module reads per agent: ``node_state`` ``[vx, vy, x, y]``, or
    ``node_state_action``, the node state and the agent's action (then E_t carries every agent's
    action at t, as a next-state predictor's does). Null: ``node_state`` for a new (``joint``)
    module, and for a loaded one what it was trained on (an action predictor reads node states,
    a state predictor node states and actions; the run notes which in its ``recipe.yaml``). A
    value given with a loaded module must be what it reads."""
    hidden_size: int = setting(8, ge=1)
    """Size H of E_i, the GN module's hidden node state (paper: 8); a loaded module must have
    this size."""
    hidden_features: int = setting(8, ge=1)
    """Width of the GN module's MLPs (paper: 8); a loaded module must have this width (a
    predictor of ``marl-gn predict`` has ``predict.model.hidden_size``)."""
    num_steps: int = setting(1, ge=1)
    """Message-passing steps per time step; a loaded module must have as many."""
    graph: Literal["full", "knn", "radius"] = "full"
    """The agents' graph: ``full``, every ordered pair (the paper, N(N-1) edges); ``knn``, each
    agent receives from its ``k`` nearest agents, rebuilt from the positions at every step (N k
    edges: the embedding's cost grows with N k, not N^2); ``radius``, from every agent within
    ``radius``. The hidden graph of t-1 carries over whatever the edges are."""
    k: int = setting(4, ge=1)
    """Neighbours per agent of ``graph: knn`` (at most N - 1, which gives the full graph)."""
    radius: float = setting(0.5, gt=0)
    """Reach of ``graph: radius``, in world units (agents start in [-1, 1]^2, or [-s, s]^2 with
    the torch backend's ``env.task_kwargs.world_scale``; with ``constant_density`` a radius keeps
    its mean number of neighbours at every N)."""
    edge_features: bool = False
    """Give every edge the sender's position relative to the receiver and their distance (3
    numbers), for a new (``joint``) GN module."""
    lr: float | None = setting(None, gt=0)
    """Adam learning rate of the GN module when it is trained (``joint``, ``finetune``); unset,
    the critics' ``critic_lr``. At the critics' 1e-2 one run in three diverged, at 1e-3 none, but
    the quickstart learnt more slowly (docs/results.md)."""
    pretrain: PretrainConfig = field(default_factory=PretrainConfig)
    """Pretraining by prediction in the same run (``frozen`` and ``finetune`` without a
    ``checkpoint``)."""
    aux_weight: float = setting(0.0, ge=0)
    """Weight of an auxiliary one-step state-prediction loss on replay data, added to the critic
    loss; 0 turns it off. The GN decoder predicts the change of every node state in its own
    units: ``(s_{t+1} - s_t) / scale`` for a loaded (``finetune``) state predictor, as
    ``marl-gn predict`` trained it (its checkpoint's ``scale``), the change itself for a new
    (``joint``) module. Refused with ``mode: frozen`` (nothing it could train) and with an action
    predictor (its decoder predicts actions, not states)."""
    normalize: Literal["none", "checkpoint", "layernorm"] = "none"
    """A fixed map of E before the actors and critics read it: ``none``, E as the GN module gives
    it (the paper); ``checkpoint``, each of its H numbers standardized with the mean and standard
    deviation that ``marl-gn predict`` stored in the predictor checkpoint (over its training data;
    loaded modes only, and refused for a checkpoint written before the statistics were stored:
    run ``marl-gn predict`` again, or use ``layernorm``); ``layernorm``, each agent's E_i over its
    H numbers, without learnt scale or shift (any mode). The hidden graph carried to t+1 is never
    mapped; a policy that reads h^{t-1} (an embedding on actions) reads it mapped the same way. A
    prediction-trained E is the GN block's linear node output: an audit found per-dimension means
    down to -9.3 and an rms of 6.3 against 0.72 for the observation, 96% of the critic input's
    energy, and actors saturating within 5 updates. Off by default, also in the shipped pretrained
    recipes (the paper's recipe, unchanged)."""


@dataclass
class LocalObsConfig:
    """What ``policy_obs: local`` keeps of the scene (``marl_gn.modules.LocalObservation``)."""

    landmarks: int = setting(3, ge=0)
    """Nearest landmarks whose relative positions the policy reads (k)."""
    agents: int = setting(2, ge=0)
    """Nearest teammates whose relative positions the policy reads (m)."""


@dataclass
class EntityConfig:
    """The entity encoders of ``policy_obs: entity`` and ``critic_obs: entity``
    (``marl_gn.modules.EntityEncoder``): every agent's scene (itself, the landmarks, the other
    agents, their positions and velocities relative to it) as a set, encoded to a fixed size by
    a permutation-invariant block. The actor and the critic have one encoder each, trained with
    them; its weights are shared by the agents of a group."""

    block: Literal["attention", "sum", "mean", "max"] = "attention"
    """``attention``: attention pooling over the entities with the agent's own embedding as the
    query; ``sum``, ``mean``, ``max``: one GN step on the star graph whose edges run from every
    entity to the agent, with that aggregation (about half the cost of ``attention``)."""
    size: int = setting(32, ge=1)
    """Size D of the encoding of agent i's scene."""
    hidden_features: int = setting(32, ge=1)
    """Width of the encoder's MLPs (its cost grows with N (N + L) times its square)."""
    landmarks: int | None = setting(None, ge=0)
    """The k nearest landmarks each agent sees; null for all."""
    agents: int | None = setting(None, ge=0)
    """The m nearest other agents each agent sees; null for all."""


@dataclass
class ExplorationConfig:
    """Noise added to the deterministic actions while collecting."""

    kind: Literal["gaussian", "ou", "none"] = "gaussian"
    """``gaussian``: additive Gaussian, sigma annealed linearly; ``ou``: Ornstein-Uhlenbeck."""
    sigma_init: float = setting(0.3, gt=0)
    """Initial noise scale, in action units (mpe2 actions lie in [0, 1])."""
    sigma_end: float = setting(0.05, gt=0)
    """Final noise scale; must not exceed ``sigma_init``."""
    annealing_frames: int = setting(1_000_000, ge=1)
    """Frames over which the scale goes from ``sigma_init`` to ``sigma_end``."""


@dataclass
class ReplayConfig:
    """The replay buffer (TorchRL ``TensorDictReplayBuffer`` on a ``LazyTensorStorage``)."""

    size: int = setting(1_000_000, ge=1)
    """Capacity in transitions (frames); memory is taken at the first write."""
    prioritized: bool = False
    """Sample by TD error (``PrioritizedSampler``) instead of uniformly."""
    alpha: float = setting(0.6, ge=0)
    """Prioritized replay: priority exponent."""
    beta: float = setting(0.4, ge=0)
    """Prioritized replay: importance-weight exponent."""


@dataclass
class EvalConfig:
    """Evaluation: the deterministic policy on fixed seeds, K episodes."""

    every_frames: int = setting(50_000, ge=1)
    """Evaluate after every this many frames (and at the end)."""
    episodes: int = setting(20, ge=1)
    """Episodes per evaluation (K), run as that many environments side by side."""
    seed: int = setting(1_000_000, ge=0)
    """Seed of the evaluation episodes: every evaluation sees the same starts."""
    video: bool = False
    """At every evaluation, also record ``video_episodes`` episodes of the deterministic policy
    into ``RUN_DIR/videos/eval_<frames>.gif`` (logged to W&B as ``eval/video``)."""
    video_episodes: int = setting(1, ge=1)
    """Episodes per video, one after the other, from the first evaluation starts."""
    final_episodes: int = setting(100, ge=0)
    """At the end of training (not on an interrupt), evaluate the policy once more on this many
    episodes from the evaluation seeds (the first ``episodes`` of them are the periodic ones),
    logged as ``final/...``: a score with less noise than a periodic evaluation's. 0 turns it
    off."""


@dataclass
class CheckpointConfig:
    """Training checkpoints (``checkpoint.pt`` in the run folder, written atomically)."""

    every_frames: int = setting(100_000, ge=1)
    """Write a checkpoint after every this many frames (and at the end, and on Ctrl-C)."""
    save_buffer: bool = True
    """Include the replay buffer, so that a resumed run continues exactly (larger files)."""
    keep_free_mb: float = setting(100.0, ge=0)
    """Disk space (MB) a checkpoint must leave free: one that would leave less is not written,
    and the run stops with a one-line error and its last checkpoint (free space, then
    ``--resume``)."""


@dataclass
class TD3Config:
    """TD3's three changes to the DDPG update (Fujimoto et al. 2018), each its own switch and off
    by default; all three on the ``maddpg`` view make MATD3 (Ackermann et al. 2019). Actions are
    in the units of the environment's action box (mpe2: [0, 1]^5, half the width of TD3's
    [-1, 1])."""

    twin_critics: bool = False
    """Clipped double Q: a second Q network per agent, regressed on the same target
    ``r_i + gamma * min(Q1_i', Q2_i')`` (the minimum per agent, of the two target critics at the
    target actions of t + 1); the actor loss reads Q1. Both heads read the same critic input
    (for ``gn_maddpg`` the same E_i: one GN embedding, trained by both critics' losses)."""
    target_noise: float = setting(0.0, ge=0)
    """Target policy smoothing: the standard deviation of the Gaussian noise added to the target
    actions at t + 1, clipped to +-``target_noise_clip``, the action then clamped to the action
    box; 0 turns it off. TD3's 0.2 on [-1, 1] is 0.1 on mpe2's [0, 1]. Not with
    ``action: gumbel_softmax``, whose target actions are samples already."""
    target_noise_clip: float = setting(0.25, gt=0)
    """Bound of the target-smoothing noise (TD3's 0.5 on [-1, 1])."""
    policy_delay: int = setting(1, ge=1)
    """Delayed policy updates: the actors learn, and every target network moves by ``tau``, on
    every ``policy_delay``-th update (the 2nd, 4th... for 2); the critics on every update. 1:
    every update (DDPG). Counted in the learner's state, so a resumed run keeps the phase."""


@dataclass
class ImitationConfig:
    """A warm start that imitates a scripted simple_spread policy before the first RL update
    (``marl_gn.control.imitation``): a reference for how far RL climbs above the rule, not a
    default. The actors regress onto the rule's actions on states the rule visits with Gaussian
    exploration noise on its actions; the critics, the replay buffer and the schedule are as
    without it."""

    policy: Literal["unclaimed_landmark", "nearest_landmark", "greedy"] | None = None
    """The scripted policy imitated (``marl_gn.envs.SCRIPTED_REFERENCES`` and the greedy
    expert); null: no warm start."""
    frames: int = setting(20_000, ge=1)
    """Frames of the rule's (noisy) behaviour collected as the imitation data."""
    noise: float = setting(0.1, ge=0)
    """Standard deviation of the Gaussian noise on the rule's actions while collecting (the
    states off the rule's path that the policy will meet)."""
    updates: int = setting(2000, ge=1)
    """Adam steps on the mean squared error between the actors' and the rule's actions."""
    batch_size: int = setting(512, ge=1)
    """Transitions per imitation step."""
    lr: float = setting(1e-3, gt=0)
    """Adam learning rate of the imitation steps."""


@dataclass
class ControlConfig:
    """Multi-agent DDPG with one of three critic views (``marl-gn train``)."""

    algorithm: str = setting("maddpg", choices=ALGORITHMS)
    """What agent i's critic sees: ``ddpg`` (o_i, a_i), ``maddpg`` (every o and a), ``gn_maddpg``
    (o_i, a_i, E_i); a name of the algorithm declarations (``marl_gn.config.algorithms``)."""
    action: Literal["tanh", "gumbel_softmax"] = "tanh"
    """How the actor's output becomes an action: ``tanh``, a deterministic action mapped onto the
    action box, explored with ``exploration`` noise; or ``gumbel_softmax`` (openai/maddpg on MPE),
    a Gumbel-softmax sample over the 5 logits, drawn while collecting and in the losses, with
    ``softmax(logits)`` in evaluation; it is its own exploration (``exploration.kind: none``) and
    needs the mpe2 action box [0, 1]^5. ``actor_reg`` then weighs the logits, as openai's."""
    actor_update: Literal["own", "joint"] = "own"
    """Which actions agent i's policy loss ``-Q_i`` is evaluated at: ``own``, a_i from the current
    policy and every other agent's action replayed (openai/maddpg, whose details the paper
    adopts); ``joint``, every agent's action of the group from the current actors (TorchRL's
    ``DDPGLoss`` and BenchMARL's MADDPG), so Q_i's gradient also reaches the other agents'
    actors. The same for ``ddpg`` and a node-state embedding, whose Q_i reads a_i alone."""
    policy_sees_embedding: bool = True
    """``gn_maddpg``: the policy reads (o_i, E_i) as in the paper; false for o_i alone
    (decentralized execution). With an embedding on actions (a state predictor's, or
    ``embedding.inputs: node_state_action``) the policy reads the hidden graph of t - 1, h_i^{t-1}:
    E_t needs the agent's own action at t."""
    policy_obs: Literal["observation", "local", "entity"] = "observation"
    """What the policy reads of agent i's own view: ``observation``, MPE's o_i (its size grows
    with N); ``local``, agent i's velocity and position and the relative positions of its
    ``local_obs.landmarks`` nearest landmarks and ``local_obs.agents`` nearest teammates, a fixed
    size; ``entity``, agent i's node state and the encoding of its scene (``entity``), a fixed
    size that does not change when landmarks or agents are reordered. With ``local`` and
    ``entity`` a policy with ``share_params: true`` runs at any N (simple_spread only)."""
    local_obs: LocalObsConfig = field(default_factory=LocalObsConfig)
    """Sizes of the local observation (``policy_obs: local``)."""
    critic_obs: Literal["observation", "local", "entity"] = "observation"
    """What agent i's critic reads in place of o_i: ``observation``, MPE's o_i; ``local``, agent
    i's local view (``local_obs``, the policy's ``local`` input: a fixed size, nearest first);
    ``entity``, the critic's own encoding of agent i's scene (``entity``). The views then read
    ``ddpg`` (x_i, a_i) and ``gn_maddpg`` (x_i, a_i, E_i), whose sizes do not grow with N, and
    ``maddpg`` (x_i, a_i, x_1, a_1, ..., x_N, a_N), whose size still does. simple_spread only."""
    entity: EntityConfig = field(default_factory=EntityConfig)
    """The entity encoders (``policy_obs: entity``, ``critic_obs: entity``)."""
    share_params: bool = False
    """One actor and one critic network shared by the agents of a group (needed to evaluate a
    policy at another number of agents)."""
    network: NetworkConfig = field(default_factory=NetworkConfig)
    """Actor and critic sizes."""
    agent_id: bool = False
    """With ``share_params: true``, append a one-hot of the agent's index within its group to
    every actor's and critic's per-agent input, so that a shared network can act differently per
    agent. Such a policy runs at its training number of agents only."""
    embedding: EmbeddingConfig = field(default_factory=EmbeddingConfig)
    """The GN embedding (``gn_maddpg`` only)."""
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)
    """Exploration noise."""
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    """Replay buffer."""
    total_frames: int = setting(1_500_000, ge=1)
    """Frames to collect in all (openai/maddpg: 60,000 episodes of 25 steps)."""
    frames_per_batch: int = setting(100, ge=1)
    """Frames collected between two rounds of updates; a multiple of ``env.num_envs *
    env.max_steps`` (every batch holds whole episodes)."""
    updates_per_batch: int = setting(1, ge=1)
    """Gradient updates (of every group) after each batch once warm-up is over."""
    batch_size: int = setting(1024, ge=1)
    """Transitions per gradient update."""
    warmup_frames: int = setting(25_600, ge=0)
    """Frames collected before the first update."""
    imitation: ImitationConfig = field(default_factory=ImitationConfig)
    """A warm start that imitates a scripted policy (simple_spread; off by default)."""
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    """A control recipe trained first, whose learner this run starts from (off by default)."""
    init_from: str | None = None
    """A training run folder (or its ``checkpoint.pt``) whose learner this run starts from: every
    actor, critic, target and GN-module tensor whose name and shape match is copied (with
    ``share_params`` and inputs that do not grow with N, ``policy_obs: local`` and
    ``critic_obs: local``, all of them, from a run at any N); the optimizers, the replay buffer
    and the exploration schedule start fresh. Null: random initial weights. A curriculum trains
    at N = 3, then at 6 from that run, and so on (EPC, Long et al. 2020)."""
    actor_lr: float = setting(1e-2, gt=0)
    """Adam learning rate of the actors."""
    critic_lr: float = setting(1e-2, gt=0)
    """Adam learning rate of the critics (and of the GN module when it is trained)."""
    lr_reference_agents: int | None = setting(None, ge=1)
    """Learning rates per N: the number of agents at which ``actor_lr``, ``critic_lr`` and
    ``embedding.lr`` hold as given; at N agents each is multiplied by ``(reference / N) **
    lr_agents_power`` (``marl_gn.control.builders.lr_factor``), so one recipe carries its rates
    to another N. Null: the rates as given at every N."""
    lr_agents_power: float = setting(0.5, ge=0)
    """The exponent of ``lr_reference_agents``' factor (1: rates inversely proportional to N;
    0.5: to its square root)."""
    lr_schedule: Literal["constant", "linear", "cosine"] = "constant"
    """Every learning rate over the training's updates: ``constant``, or a ``linear`` or
    ``cosine`` decay from the recipe's rate, after u of the run's U updates ``1 - (1 - f) u / U``
    or ``f + (1 - f) (1 + cos(pi u / U)) / 2`` times it, f = ``lr_end_factor`` (PyTorch's
    ``LambdaLR``, saved in checkpoints)."""
    lr_end_factor: float = setting(0.1, ge=0, le=1)
    """Fraction of each learning rate that ``lr_schedule`` ends at."""
    adam_eps: float = setting(1e-8, gt=0)
    """Adam's epsilon, of every optimizer (PyTorch's default 1e-8)."""
    gamma: float = setting(0.95, ge=0, le=1)
    """Discount of the TD target."""
    n_step: int = setting(1, ge=1)
    """Steps n of the critic target ``sum_{k<n} gamma^k r_{t+k} + gamma^n Q'(s_{t+n},
    mu'(s_{t+n}))``, cut at the episode's end: a terminated episode does not bootstrap, a
    truncated one bootstraps from its last state with the power of gamma of the steps taken
    (TorchRL ``MultiStep`` on each collected batch); 1 is TD(0)."""
    reward_scale: float = setting(1.0, gt=0)
    """Rewards are multiplied by this in the critic target only (the replay buffer stores the
    scaled rewards; logged returns stay in the task's units)."""
    return_norm: Literal["none", "running"] = "none"
    """Value scale: ``none``, the rewards as they are (times ``reward_scale``); ``running``,
    every group's rewards divided by the running standard deviation of its discounted
    return-to-go over the episodes collected so far (``marl_gn.control.returns.ReturnScale``,
    saved in checkpoints), so that Q stays near unit scale at any N. Stored scaled, in the
    replay buffer; logged returns and evaluations stay in the task's units."""
    tau: float = setting(0.01, gt=0, le=1)
    """Soft target update: target <- (1 - tau) target + tau online, after every update."""
    actor_reg: float = setting(1e-3, ge=0)
    """Weight of ``mean(p^2)`` of the actors' pre-tanh outputs added to the actor loss; keeps
    the tanh out of saturation (openai/maddpg: 1e-3 on its logits). Without it the actors tend to
    saturate into equal opposite pushes, a policy that stands still."""
    max_grad_norm: float = setting(0.5, gt=0)
    """Gradient norm clip of actor and critic, separately."""
    td3: TD3Config = field(default_factory=TD3Config)
    """TD3 / MATD3: twin critics, target policy smoothing, delayed policy updates (all off)."""
    model: ModelConfig = field(default_factory=ModelConfig)
    """A dynamics model and value expansion of the critics' target (off)."""
    compile: bool = False
    """``torch.compile`` every group's loss (TorchRL's ``DDPGLoss``: actor, critic, GN embedding,
    TD target; inductor, default mode), the same losses as eager to float tolerance. ``ddpg``
    and ``maddpg`` only: for ``gn_maddpg`` the compiled loss
    gave the GN module another gradient than the eager one, and the recipe is refused. Off by
    default: on the 2 CPU cores of December 2026 compiling takes minutes and the eager update
    measured as fast or faster (docs/control.md)."""
    log_every_frames: int = setting(5_000, ge=1)
    """Log the training metrics (losses, episode return, speed) after every this many frames."""
    eval: EvalConfig = field(default_factory=EvalConfig)
    """Evaluation."""
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    """Checkpoints."""
