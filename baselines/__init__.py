"""Baseline policies for the harness: the blind cruise and stable-baselines3 models."""
