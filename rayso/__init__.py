"""rayso: dynamic resource allocation in systems-of-systems with two-tier RL on Ray."""

__version__ = "0.1.0"
