"""Q-learning drones: Double DQN (paper sec. 2.1, 3.4) and PQN (docs/design.md section 8).

Only numpy and torch are needed: evaluation code can load a trained policy
(:func:`load_policy`) without the training scripts or the environment.
"""

from __future__ import annotations

from swarm_patrol.agents.checkpoint import (
    CheckpointError,
    export_policy,
    load_checkpoint,
    save_checkpoint,
)
from swarm_patrol.agents.ddqn import (
    DDQNConfig,
    advantage_correction,
    double_dqn_target,
    epsilon_at,
    soft_update_,
    td_loss,
)
from swarm_patrol.agents.exploration import EpsilonGreedy
from swarm_patrol.agents.learner import MultiDroneDDQN
from swarm_patrol.agents.networks import (
    NETWORKS,
    CpuLayerNormQNetwork,
    CpuQNetwork,
    PaperQNetwork,
    QEnsemble,
    QNetworkStack,
    count_parameters,
    make_q_network,
)
from swarm_patrol.agents.policy import (
    Policy,
    average_policies,
    ensemble_member,
    ensemble_policies,
    load_policy,
)
from swarm_patrol.agents.pqn import MultiDronePQN, PQNConfig, q_lambda_returns
from swarm_patrol.agents.q_learner import WEIGHTS, DroneQLearner, masked_q
from swarm_patrol.agents.replay import ReplayMemory, ReplaySample

__all__ = [
    "NETWORKS",
    "WEIGHTS",
    "CheckpointError",
    "CpuLayerNormQNetwork",
    "CpuQNetwork",
    "DDQNConfig",
    "DroneQLearner",
    "EpsilonGreedy",
    "MultiDroneDDQN",
    "MultiDronePQN",
    "PQNConfig",
    "PaperQNetwork",
    "Policy",
    "QEnsemble",
    "QNetworkStack",
    "ReplayMemory",
    "ReplaySample",
    "advantage_correction",
    "average_policies",
    "count_parameters",
    "double_dqn_target",
    "ensemble_member",
    "ensemble_policies",
    "epsilon_at",
    "export_policy",
    "load_checkpoint",
    "load_policy",
    "make_q_network",
    "masked_q",
    "q_lambda_returns",
    "save_checkpoint",
    "soft_update_",
    "td_loss",
]
