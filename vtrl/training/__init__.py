"""Shared machinery of the training recipes: presets, loggers, distributed set-up, schedules."""
