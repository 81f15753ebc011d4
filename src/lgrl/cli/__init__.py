"""Command-line interface: ``lgrl <command>``; one module per command with a ``register`` function."""
