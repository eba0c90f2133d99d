"""Orchestration (layer 4): reproductions of the seed papers."""
