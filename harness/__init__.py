"""The evaluation harness: policies x scenarios x seeds, one record per episode, tables, figures.

It is the one place that brings environments and policies together (the env knows nothing of
planners; planners know nothing of the env). ``evaluate.py`` is its command-line front door.
"""
