"""Errors about a patient's files: each names the file and says how to recover."""


class ProfileError(Exception):
    def __init__(self, path, problem: str, fix: str = "") -> None:
        self.path, self.problem, self.fix = str(path), problem, fix
        super().__init__(f"{self.path}: {problem}" + (f" ({fix})" if fix else ""))
