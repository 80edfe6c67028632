"""Persistent state: SQLAlchemy models, the database connection, photos, keys and model versions."""
