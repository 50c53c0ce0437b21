"""Particle beliefs over compiled-model states and their rejection-sampling updater."""

from rospomdp.belief.particles import BeliefDepletedError, ParticleBelief, UpdateStats

__all__ = ["BeliefDepletedError", "ParticleBelief", "UpdateStats"]
