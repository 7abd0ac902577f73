"""hw1: information theory for RL."""
