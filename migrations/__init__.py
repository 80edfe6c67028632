"""Alembic migrations of the ScanHD database (applied with ``scanhd db upgrade``)."""
