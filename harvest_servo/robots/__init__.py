"""Robot models (layer 2): kinematic chains, their Jacobians and inverse kinematics."""
