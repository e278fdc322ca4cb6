"""The embedded world: procedural nuPlan-like roads, scenarios, a rule-based expert and dataset export."""

from __future__ import annotations
