"""Closed-loop simulation of the embedded world: planner interface, runner, agents, nuPlan closed-loop score."""

from __future__ import annotations
