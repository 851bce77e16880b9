"""hrca: human-robot collaborative assembly by imitation learning and force control."""

__version__ = "0.1.0"
