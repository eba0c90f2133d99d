"""Worlds (layer 3): kinematic simulators behind one small interface."""
