"""DESPOT kernel (placeholder until the planner lands)."""
