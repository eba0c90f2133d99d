"""Edges (layer 5): figures and Markdown reports."""
