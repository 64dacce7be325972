"""Command-line tools behind the ``tvsmc`` entry point."""
