"""implied-study: browser platform for human-robot collaboration preference-learning studies."""

__version__ = "0.1.0"
