"""ftplan service: every interface to the solver (API schemas, the ``ftplan`` command line)."""
