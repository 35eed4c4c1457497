"""Errors that reach a person: each names the file, the key and the fix."""


class ConfigError(Exception):
    """A file we read is malformed. The message says which file, which key, and what would fix it."""

    def __init__(self, path, key: str, problem: str, fix: str = "") -> None:
        self.path, self.key, self.problem, self.fix = str(path), key, problem, fix
        where = f"{self.path}: {key}" if key else self.path
        super().__init__(f"{where}: {problem}" + (f" ({fix})" if fix else ""))
