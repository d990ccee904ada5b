"""Reading YAML input files safely, with a line number for every node.

Everything that can go wrong before schema validation becomes a located
:class:`~mission.errors.Problem`: missing or unreadable file, a directory, a file over
:data:`MAX_BYTES`, bytes that are not UTF-8 (with the byte offset), YAML syntax errors (line and
column), duplicate keys in a mapping (YAML would silently keep the last one), nesting deeper than
:data:`MAX_DEPTH`, a top level that is not a mapping, and YAML 1.1-only number forms (``017``,
``0x1F``, ``0b101``, ``2:30``, ``1_000``) and yes/no/on/off booleans, which YAML 1.1 and 1.2
readers read differently (refused, not guessed). Only :class:`yaml.SafeLoader` is used,
so no tag can construct arbitrary Python objects.
"""

from __future__ import annotations

import os
import re
import stat
from dataclasses import dataclass, field
from typing import Any

import yaml

from mission.errors import InputError, Problem

#: Largest accepted input file, bytes (1 MiB): a mission file is a few kB; anything bigger is
#: a mistake (a log or a binary passed by accident) and must not be parsed.
MAX_BYTES = 1 << 20

#: Deepest accepted nesting of mappings/sequences (a mission needs 5).
MAX_DEPTH = 32

#: A node path: mapping keys (as str) and sequence indices (as str), from the top level.
NodePath = tuple[str, ...]


@dataclass(frozen=True)
class YamlDocument:
    """A parsed YAML mapping plus where each of its nodes starts.

    Attributes:
        path: the file as given by the user.
        data: the top-level mapping (plain dicts, lists and scalars).
        lines: 1-based line of every node, keyed by node path (mapping entries map to the line
            of their key; ``()`` is the top level).
        problems: problems found while parsing that do not stop validation (duplicate keys:
            ``data`` holds the last value, as YAML does, so the rest can still be checked).
    """

    path: str
    data: dict[str, Any]
    lines: dict[NodePath, int] = field(default_factory=dict)
    problems: tuple[Problem, ...] = ()

    def line_of(self, loc: tuple[Any, ...] | NodePath) -> int:
        """Line of the deepest existing node along ``loc`` (the parent for a missing field)."""
        return line_of(self.lines, loc)


_PLAIN = re.compile(r"[^\s.:'\"\\]+")


def field_path(loc: tuple[Any, ...] | NodePath) -> str:
    """Dotted field path for messages; odd keys (spaces, dots, control characters) are quoted
    so a problem always stays on one line and unambiguous."""
    return ".".join(
        p
        if isinstance(p, str) and p.isprintable() and _PLAIN.fullmatch(p)
        else repr(p)
        if isinstance(p, str)
        else str(p)
        for p in loc
    )


def line_of(lines: dict[NodePath, int], loc: tuple[Any, ...]) -> int:
    """1-based line of the deepest node of ``lines`` on the path ``loc`` (0 when unknown)."""
    parts = tuple(str(p) for p in loc)
    for n in range(len(parts), -1, -1):
        got = lines.get(parts[:n])
        if got:
            return got
    return 0


def read_bytes_checked(
    path: str | os.PathLike[str], max_bytes: int = MAX_BYTES, what: str = "file"
) -> bytes:
    """Read a whole input file, refusing directories, non-regular files (a FIFO or a device
    would block or never end), unreadable files and files over ``max_bytes`` (bytes).

    Raises:
        InputError: located at the file (line 0) with the reason.
    """
    name = str(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise InputError(Problem(name, 0, "", "file not found")) from None
    except IsADirectoryError:
        raise InputError(Problem(name, 0, "", f"is a directory, expected a {what}")) from None
    except PermissionError:
        raise InputError(Problem(name, 0, "", "permission denied: cannot read file")) from None
    except (OSError, ValueError) as e:  # ValueError: a NUL byte in the name
        why = getattr(e, "strerror", None) or str(e)
        raise InputError(Problem(name, 0, "", f"cannot read file: {why}")) from None
    try:
        st = os.fstat(fd)  # of what was opened (no race with a swapped name)
        if stat.S_ISDIR(st.st_mode):
            raise InputError(Problem(name, 0, "", f"is a directory, expected a {what}"))
        if not stat.S_ISREG(st.st_mode):
            kind = _KINDS.get(stat.S_IFMT(st.st_mode), "not a regular file")
            raise InputError(
                Problem(name, 0, "", f"is a {kind}, not a regular file: expected a {what}")
            )
        if st.st_size > max_bytes:
            raise InputError(_too_big(name, max_bytes, what))
        os.set_blocking(fd, True)
        with os.fdopen(fd, "rb") as f:
            fd = -1
            data = f.read(max_bytes + 1)  # never more than needed, even if the file grows
    except OSError as e:
        raise InputError(Problem(name, 0, "", f"cannot read file: {e.strerror or e}")) from None
    finally:
        if fd >= 0:
            os.close(fd)
    if len(data) > max_bytes:
        raise InputError(_too_big(name, max_bytes, what))
    return data


_KINDS = {
    stat.S_IFIFO: "FIFO (named pipe)",
    stat.S_IFCHR: "character device",
    stat.S_IFBLK: "block device",
    stat.S_IFSOCK: "socket",
}


def _too_big(name: str, max_bytes: int, what: str) -> Problem:
    return Problem(
        name,
        0,
        "",
        f"file is larger than the {max_bytes / 2**20:g} MiB limit for a {what} "
        "(is this the right file?)",
    )


def decode_utf8(name: str, data: bytes) -> str:
    """Decode ``data`` as UTF-8 (a leading BOM is dropped); the error names the byte offset."""
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        raise InputError(
            Problem(
                name,
                line,
                "",
                f"not UTF-8 text: invalid byte 0x{data[e.start]:02x} at byte offset {e.start}",
            )
        ) from None


class Loader(yaml.SafeLoader):
    """:class:`yaml.SafeLoader` that also reads YAML 1.2 floats such as ``1e3`` as numbers.

    YAML 1.1 (PyYAML) requires a dot in exponent floats and would read ``1e3`` as a string.
    Only the float resolver is added: construction stays SafeLoader's.
    """


Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _mark_problem(name: str, err: yaml.YAMLError) -> Problem:
    mark = getattr(err, "problem_mark", None) or getattr(err, "context_mark", None)
    problem = getattr(err, "problem", None) or str(err)
    context = getattr(err, "context", None)
    msg = f"YAML syntax error: {problem}"
    if context:
        msg += f" ({context})"
    if mark is not None:
        return Problem(name, mark.line + 1, "", msg, column=mark.column + 1)
    return Problem(name, 0, "", msg)


def _reader_problem(name: str, text: str, err: yaml.reader.ReaderError) -> Problem:
    pos = err.position
    line = text.count("\n", 0, pos) + 1
    col = pos - (text.rfind("\n", 0, pos) + 1) + 1
    return Problem(
        name, line, "", f"character U+{err.character:04X} is not allowed in YAML text", column=col
    )


_INT_TAG = "tag:yaml.org,2002:int"
_FLOAT_TAG = "tag:yaml.org,2002:float"
_BOOL_TAG = "tag:yaml.org,2002:bool"
#: YAML 1.1 number forms PyYAML reads as numbers but YAML 1.2 (and every reader) does not
#: agree on: leading-zero octal ``017`` (= 15), ``0x1F``, ``0b101``, base-60 ``2:30`` (= 150)
#: and digit separators ``1_000``.
_YAML11_FORMS = (
    (re.compile(r"^[-+]?0b[0-1_]+$"), "binary integer"),
    (re.compile(r"^[-+]?0x[0-9a-fA-F_]+$"), "hexadecimal integer"),
    (re.compile(r"^[-+]?0[0-9_]+$"), "leading-zero octal integer"),
    (re.compile(r"^[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+(?:\.[0-9_]*)?$"), "base-60 number"),
    (re.compile(r"_"), "number with '_' digit separators"),
)


def yaml11_number_form(node: yaml.Node) -> str | None:
    """What YAML 1.1-only form a plain scalar is written in (None: an ordinary scalar).

    skyform refuses these forms rather than guess: PyYAML (YAML 1.1) reads ``017`` as 15 and
    ``2:30`` as 150, YAML 1.2 reads them as 17 and a string.  Booleans other than
    true/false (``yes``, ``no``, ``on``, ``off``) are refused for the same reason.
    """
    if not isinstance(node, yaml.ScalarNode) or node.style is not None:
        return None  # quoted scalars are strings, as written
    if node.tag in (_INT_TAG, _FLOAT_TAG):
        for rx, kind in _YAML11_FORMS:
            if rx.search(node.value):
                return kind
    elif node.tag == _BOOL_TAG and node.value.lower() not in ("true", "false"):
        return "boolean spelled yes/no/on/off"
    return None


def _form_problem(name: str, loader: yaml.SafeLoader, node: yaml.Node, path: NodePath) -> Problem:
    kind = yaml11_number_form(node)
    try:
        read_as = repr(loader.construct_object(node))
    except Exception:  # e.g. an integer too long to convert
        read_as = "?"
    hint = (
        "write true or false"
        if kind and kind.startswith("boolean")
        else "write a plain decimal number (e.g. 17, 150, 31), or quote it for a string"
    )
    return Problem(
        name,
        node.start_mark.line + 1,
        field_path(path),
        f"{node.value!r} is a YAML 1.1 {kind} (YAML 1.1 reads it as {read_as}, YAML 1.2 "
        f"differently); {hint}",
        column=node.start_mark.column + 1,
    )


def _key_str(loader: yaml.SafeLoader, node: yaml.Node) -> str:
    if isinstance(node, yaml.ScalarNode):
        return str(loader.construct_object(node))
    return f"<{node.id}>"  # a complex key; the schema rejects it (keys must be strings)


def _walk(name: str, loader: yaml.SafeLoader, root: yaml.Node) -> tuple[dict, list[Problem]]:
    """Record every node's line; find duplicate keys and excessive nesting (iteratively)."""
    lines: dict[NodePath, int] = {(): root.start_mark.line + 1}
    problems: list[Problem] = []
    seen: set[int] = set()  # aliases may make the graph recursive: visit each node once
    stack: list[tuple[yaml.Node, NodePath]] = [(root, ())]
    while stack:
        node, path = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        if len(path) > MAX_DEPTH:
            problems.append(
                Problem(
                    name,
                    node.start_mark.line + 1,
                    field_path(path),
                    f"nested deeper than {MAX_DEPTH} levels",
                )
            )
            continue
        if isinstance(node, yaml.MappingNode):
            first: dict[str, int] = {}
            for key_node, value_node in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue  # '<<' merge keys: the constructor flattens them
                key = _key_str(loader, key_node)
                line = key_node.start_mark.line + 1
                if key in first:
                    problems.append(
                        Problem(
                            name,
                            line,
                            field_path((*path, key)),
                            f"duplicate key (first given on line {first[key]}); "
                            "YAML would silently keep only the last one",
                        )
                    )
                    continue
                first[key] = line
                child = (*path, key)
                if yaml11_number_form(key_node):
                    problems.append(_form_problem(name, loader, key_node, child))
                lines.setdefault(child, line)
                stack.append((value_node, child))
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                child = (*path, str(i))
                lines.setdefault(child, item.start_mark.line + 1)
                stack.append((item, child))
        elif yaml11_number_form(node):
            problems.append(_form_problem(name, loader, node, path))
    return lines, problems


def parse_yaml(name: str, text: str) -> YamlDocument:
    """Parse YAML ``text`` (from file ``name``) into a mapping with node lines.

    Raises:
        InputError: syntax errors, duplicate keys, too deep nesting, not a mapping.
    """
    try:
        loader = Loader(text)  # the reader rejects control characters here already
    except yaml.reader.ReaderError as e:
        raise InputError(_reader_problem(name, text, e)) from None
    try:
        try:
            root = loader.get_single_node()
        except yaml.reader.ReaderError as e:
            raise InputError(_reader_problem(name, text, e)) from None
        except yaml.YAMLError as e:
            raise InputError(_mark_problem(name, e)) from None
        except RecursionError:
            raise InputError(
                Problem(name, 0, "", f"YAML nested too deeply (limit {MAX_DEPTH} levels)")
            ) from None
        if root is None:
            raise InputError(Problem(name, 1, "", "file is empty: expected a YAML mapping"))
        if not isinstance(root, yaml.MappingNode):
            kind = "a sequence" if isinstance(root, yaml.SequenceNode) else "a scalar"
            raise InputError(
                Problem(
                    name,
                    root.start_mark.line + 1,
                    "",
                    f"top level must be a mapping of keys to values, got {kind}",
                )
            )
        try:
            lines, problems = _walk(name, loader, root)
        except yaml.YAMLError as e:
            raise InputError(_mark_problem(name, e)) from None
        except ValueError as e:  # e.g. an integer longer than Python's 4300-digit limit
            raise InputError(Problem(name, 0, "", f"YAML value cannot be read: {e}")) from None
        if any("nested deeper" in p.message or "YAML 1.1" in p.message for p in problems):
            raise InputError(sorted(problems, key=lambda p: (p.line, p.column)))
        try:
            data = loader.construct_document(root)
        except yaml.YAMLError as e:
            raise InputError(_mark_problem(name, e)) from None
        except RecursionError:
            raise InputError(Problem(name, 0, "", "YAML structure is recursive")) from None
        except ValueError as e:
            raise InputError(Problem(name, 0, "", f"YAML value cannot be read: {e}")) from None
    finally:
        loader.dispose()
    return YamlDocument(name, data, lines, tuple(problems))


def load_yaml(path: str | os.PathLike[str]) -> YamlDocument:
    """Read and parse a YAML mapping file with every check of this module.

    Raises:
        InputError: located problems (the file cannot be used).
    """
    name = str(path)
    return parse_yaml(name, decode_utf8(name, read_bytes_checked(path, what="YAML file")))
