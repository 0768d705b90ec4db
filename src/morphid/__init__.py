"""morphid: identify a reconfigurable quadruped's body from its own motion."""

__version__ = "0.1.0"
