"""Orchestrations over the library: the demo and the ablation (they train, evaluate and render)."""
