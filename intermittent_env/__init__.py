"""Simulation core, MTL library and environments for intermittent-communication MAS."""
