"""YAML as people write it, read defensively: the profile and run-file loaders' one way in.

PyYAML's YAML 1.1 reads `1e-5` as a string; here it is the number YAML 1.2 means. Beyond that:
- `read_file` opens only regular files (a FIFO or device is refused before any read, so nothing blocks), reads
  at most MAX_FILE_BYTES and wants UTF-8 text;
- `load` refuses duplicate keys (YAML requires unique keys; PyYAML would keep the last), nesting deeper than
  MAX_DEPTH, a document larger than MAX_NODES values once its aliases are expanded (a "billion laughs" is a
  few lines of aliases), and aliases that make a value contain itself.
Every error is one line naming the source; no error message formats a whole value (errors.brief).
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path
from typing import Any

import yaml
from yaml.composer import ComposerError
from yaml.constructor import ConstructorError
from yaml.nodes import MappingNode, Node, SequenceNode

from quadcal.errors import InputError, brief

MAX_FILE_BYTES = 64 * 1024  # a profile is ~3 KB, a run file ~1 KB; PyYAML parses this much in about a second
MAX_DEPTH = 32  # nested mappings and lists; a profile nests 4 deep, a sweep 5
MAX_NODES = 100_000  # values in a document with its aliases expanded

# YAML 1.2 core-schema floats, which include exponents without a dot (1e-5, 2E3) that YAML 1.1 lacks.
_FLOAT_1_2 = re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?$|^[-+]?\.(?:inf|Inf|INF)$"
                        r"|^\.(?:nan|NaN|NAN)$")
_MERGE_TAG = "tag:yaml.org,2002:merge"
_KINDS = {stat.S_IFDIR: "a directory", stat.S_IFIFO: "a FIFO", stat.S_IFSOCK: "a socket",
          stat.S_IFCHR: "a character device", stat.S_IFBLK: "a block device"}


class _Loader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 floats, a nesting cap while composing, and no duplicate keys."""

    _depth = 0

    def compose_node(self, parent: Node | None, index: Any) -> Node | None:
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise ComposerError(None, None, f"nested deeper than {MAX_DEPTH} levels (the cap)",
                                    self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node: MappingNode, deep: bool = False) -> dict[Any, Any]:
        if isinstance(node, MappingNode):
            first: dict[Any, Node] = {}
            for key_node, _ in node.value:
                if key_node.tag == _MERGE_TAG:
                    continue  # `<<: *base` keys are meant to be overridden
                key = self.construct_object(key_node, deep=True)
                try:
                    earlier = first.setdefault(key, key_node)
                except TypeError:
                    continue  # an unhashable key: the base constructor reports it
                if earlier is not key_node:
                    raise ConstructorError(None, None, f"duplicate key {brief(key)} (first at line "
                                           f"{earlier.start_mark.line + 1})", key_node.start_mark)
        return super().construct_mapping(node, deep=deep)


_Loader.yaml_implicit_resolvers = {key: [(tag, rx) for tag, rx in resolvers if tag != "tag:yaml.org,2002:float"]
                                   for key, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_1_2, list("-+0123456789."))


def read_file(path: Path, what: str, error: type[InputError] = InputError) -> str:
    """The text of a regular file of at most MAX_FILE_BYTES, as UTF-8; `what` names it in errors ("profile")."""
    try:
        # O_NONBLOCK: opening a FIFO must not wait for a writer; the file's kind is checked on the open descriptor.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        raise error(f"{path}: {what} not found") from None
    except OSError as exc:
        raise error(f"{path}: cannot read {what} ({exc.strerror})") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise error(f"{path}: {what} is {_KINDS.get(stat.S_IFMT(mode), 'not a regular file')}, "
                        "expected a regular file")
        data = _read_at_most(fd, MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise error(f"{path}: cannot read {what} ({exc.strerror})") from None
    finally:
        os.close(fd)
    if len(data) > MAX_FILE_BYTES:
        raise error(f"{path}: {what} is larger than {MAX_FILE_BYTES // 1024} KiB (the cap)")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: {what} is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start})") from None


def _read_at_most(fd: int, limit: int) -> bytes:
    parts: list[bytes] = []
    size = 0
    while size < limit and (part := os.read(fd, limit - size)):
        parts.append(part)
        size += len(part)
    return b"".join(parts)


def load(text: str, source: str, error: type[InputError] = InputError) -> Any:
    """Parse YAML text; a syntax error raises `error` with one line: "<source>: not valid YAML at line L, column C"."""
    loader = None
    try:
        loader = _Loader(text)  # the reader refuses control characters already here
        node = loader.get_single_node()
        if node is None:
            return None
        _check_expanded_size(node)
        return loader.construct_document(node)
    except yaml.reader.ReaderError as exc:
        raise error(f"{source}: not valid YAML: character #x{exc.character:04x} at offset {exc.position}: "
                    f"{exc.reason}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise error(f"{source}: not valid YAML{where}: {problem}") from None
    except ValueError as exc:  # an integer past Python's digit limit
        raise error(f"{source}: not valid YAML: {str(exc)[:80]}") from None
    finally:
        if loader is not None:
            loader.dispose()


def _check_expanded_size(root: Node) -> None:
    """Values and depth of the document with every alias expanded, counted on the node graph (each node once),
    so that a few lines of nested aliases are refused before anything is built from them."""
    size: dict[int, int] = {}
    depth: dict[int, int] = {}
    in_progress: set[int] = set()
    stack: list[tuple[Node, bool]] = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        key = id(node)
        children = _children(node)
        if children_done:
            in_progress.discard(key)
            size[key] = 1 + sum(size[id(c)] for c in children)
            depth[key] = 1 + max((depth[id(c)] for c in children), default=0)
            if size[key] > MAX_NODES:
                raise ComposerError(None, None, f"more than {MAX_NODES} values once its aliases are expanded "
                                    "(the cap)", node.start_mark)
            if depth[key] > MAX_DEPTH:
                raise ComposerError(None, None, f"nested deeper than {MAX_DEPTH} levels once its aliases are "
                                    "expanded (the cap)", node.start_mark)
            continue
        if key in size:
            continue
        if key in in_progress:  # reached again below itself: an alias inside its own anchor
            raise ComposerError(None, None, "an alias refers to a value that contains it", node.start_mark)
        in_progress.add(key)
        stack.append((node, True))
        stack.extend((c, False) for c in children if id(c) not in size)


def _children(node: Node) -> list[Node]:
    if isinstance(node, SequenceNode):
        return list(node.value)
    if isinstance(node, MappingNode):
        return [n for pair in node.value for n in pair]
    return []
