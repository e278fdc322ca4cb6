"""The embedded world: procedural nuPlan-like scenarios (:mod:`.synthetic`), the closed-loop simulator with its
nuPlan-style score (:mod:`.simulation`), top-down pictures (:mod:`.render`) and the worker backends that both
the simulator and the dataset export run on (:mod:`.parallel`: a local process pool or Ray). It uses the core and
the core never imports it."""

from __future__ import annotations
