"""Retargeting (paper §3.1): a tracked hand's pose onto the simulated hand (``Retargeter``), and how well
a replay's poses follow the user (``quality``)."""

from softhand.retarget.retargeter import STRATEGIES, Retargeter

__all__ = ["STRATEGIES", "Retargeter"]
