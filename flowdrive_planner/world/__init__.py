"""The embedded world: procedural nuPlan-like scenarios (:mod:`.synthetic`), the closed-loop simulator with its
nuPlan-style score (:mod:`.simulation`) and top-down pictures (:mod:`.render`). It uses the core and the core never
imports it."""

from __future__ import annotations
