"""The ``scanhd`` command line, one module per command group.

:mod:`app.cli.main` is the entry point.
"""
