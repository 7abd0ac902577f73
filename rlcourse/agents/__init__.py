"""Reusable agents of the course (fully given to students).

- ``rlcourse.agents.sac``: soft actor-critic for continuous actions (tanh-Gaussian policy, twin Q,
  target critics with ``tau``, fixed or learned ``alpha``); see its module docstring for the API.
"""
