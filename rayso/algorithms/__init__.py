"""RLlib algorithms that RLlib itself no longer ships."""
