"""Layer 2: control laws, gain presets and the supervisor."""
