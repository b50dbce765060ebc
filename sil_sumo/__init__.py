"""sil_sumo: SUMO co-simulation of Symbolic Imitation Learning driving policies (docs/architecture.md).

The plug-in controller for your own SUMO study: ``from sil_sumo.plugin import SILController``.
"""
__version__ = "0.1.0"
