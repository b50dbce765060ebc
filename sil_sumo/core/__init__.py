"""The bottom layer: what every stage of the pipeline shares (see docs/architecture.md).

Parameters, the scenario definition, the track schema (the contract with ``converters``),
predicates, perception, the decision and phase types, the episode spec, canonical names and
errors. Nothing in ``sil_sumo.core`` imports from any other part of the project.
"""
