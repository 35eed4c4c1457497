"""Built-in node types, each registered as an entry point in ``pyproject.toml``."""
