"""Homework 5: options, SMDP planning and option-critic in the four-rooms domain (see README.md)."""
