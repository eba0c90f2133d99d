"""The safety stage, applied to every controller's output: finite limits, staleness, non-finite guards."""
