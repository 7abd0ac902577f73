"""The project's own tests: the grades mean something, the handouts are in sync, the shared library works."""
