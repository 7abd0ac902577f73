"""Homework 6: goal-conditioned RL with hindsight experience replay (bit flipping, goal-conditioned Reacher)."""
