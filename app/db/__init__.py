"""The SQL store: declarative base, typed models, engines (SQLite embedded, PostgreSQL deployed)."""
