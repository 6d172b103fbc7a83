"""Shared machinery of the training recipes: loggers, distributed set-up, schedules (presets: ``encoders.presets``)."""
