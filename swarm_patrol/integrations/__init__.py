"""Adapters between swarm_patrol and other RL libraries, each imported only on demand
(``swarm_patrol.integrations.rllib`` needs ``ray[rllib]``)."""
