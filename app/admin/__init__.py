"""Experimenter and admin area: accounts, CSRF, login rate limit, audit log, dashboard routes."""
