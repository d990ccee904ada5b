"""Located input errors: one line each, ``FILE:LINE: path.to.field: message``, exit code 2."""

from __future__ import annotations

from dataclasses import dataclass

EXIT_OK = 0
EXIT_VIOLATION = 1
EXIT_BAD_INPUT = 2
#: an unexpected exception (a bug): one "internal error" line, never a traceback
EXIT_INTERNAL = 3


@dataclass(frozen=True)
class Problem:
    """One problem found in an input file.

    Attributes:
        file: path as given by the user.
        line: 1-based line (0 when unknown or not line-based).
        field: dotted path to the field ('' for the whole file).
        message: what is wrong, one line.
        column: 1-based column for syntax errors (0 when unknown).
    """

    file: str
    line: int
    field: str
    message: str
    column: int = 0

    def __str__(self) -> str:
        loc = f"{self.file}:{self.line}" if self.line else self.file
        if self.column:
            loc += f":{self.column}"
        msg = " ".join(self.message.split())  # never more than one line
        return f"{loc}: {self.field}: {msg}" if self.field else f"{loc}: {msg}"


class InputError(Exception):
    """Bad user input: carries one or more located :class:`Problem` lines; the CLI exits 2."""

    def __init__(self, problems: list[Problem] | Problem | str) -> None:
        if isinstance(problems, str):
            problems = [Problem("", 0, "", problems)]
        elif isinstance(problems, Problem):
            problems = [problems]
        self.problems = problems
        super().__init__("\n".join(str(p) for p in problems))
