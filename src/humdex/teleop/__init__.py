"""Live teleoperation: the fixed-rate loop, its state machine and safety rules."""
