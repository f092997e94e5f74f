"""Scripted experts: the BFS explorer for the mazes, the motion-planning expert for the arm."""

from pomdp_plan_bench.experts.base import Expert, make_expert

__all__ = ["Expert", "make_expert"]
