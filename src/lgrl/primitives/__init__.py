"""Batched primitives: the PD base controller and the plan executor (the LLM-only policy)."""
