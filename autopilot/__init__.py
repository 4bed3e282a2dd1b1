"""F-16 backstepping autopilot: on-board Morelli model, control laws, MAVLink interface."""
