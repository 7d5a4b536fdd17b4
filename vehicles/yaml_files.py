"""YAML data files (missions, airframes): PyYAML's safe loader, refusing a key given twice,
nesting deeper than MAX_YAML_DEPTH, and files larger than a limit (read_text_bounded).

Plain PyYAML keeps the last of two equal keys silently, so a file with `mass_kg` twice would fly
on whichever came last. Both errors here are ConstructorErrors with the key's mark, so callers
that print PyYAML's errors need nothing new; callers that name the key read `.key` and `.line`.
PyYAML composes nested collections recursively: `[[[[...` 1000 deep is a RecursionError, so
the loader refuses nesting beyond MAX_YAML_DEPTH (a ComposerError with the mark) long before.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import yaml
from yaml.composer import ComposerError
from yaml.constructor import ConstructorError

MAX_YAML_DEPTH = 32  # nested lists/mappings; a mission needs ~7 (planner.edges.0.0), an airframe 1
MAX_YAML_BYTES = 1 << 20  # 1 MiB: the largest shipped mission is ~8 kB, an airframe ~3 kB


class FileTooLargeError(OSError):
    pass


def read_text_bounded(
    path: str | os.PathLike, max_bytes: int = MAX_YAML_BYTES, regular_only: bool = True
) -> str:
    """A UTF-8 file's text, reading at most max_bytes + 1 bytes (so /dev/zero cannot hang us).

    Raises FileNotFoundError, FileTooLargeError, UnicodeDecodeError, or an OSError whose
    strerror says what is wrong (e.g. "not a regular file" when regular_only).
    """
    with open(Path(path), "rb") as f:
        if regular_only and not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
            raise OSError(0, "not a regular file")
        data = f.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise FileTooLargeError(0, f"larger than the {max_bytes // 1024} KiB limit")
    return data.decode("utf-8")


class DuplicateKeyError(ConstructorError):
    def __init__(self, key, node, key_node) -> None:
        super().__init__(
            "while constructing a mapping", node.start_mark, f"duplicate key {key!r}", key_node.start_mark
        )
        self.key = key
        self.line = key_node.start_mark.line + 1  # 1-based, of the second occurrence


class UnhashableKeyError(ConstructorError):
    """A list or a mapping used as a key (PyYAML's own wording)."""

    def __init__(self, key, node, key_node) -> None:
        super().__init__(
            "while constructing a mapping", node.start_mark, "found unhashable key", key_node.start_mark
        )
        self.key = key
        self.line = key_node.start_mark.line + 1


class UniqueKeyLoader(yaml.SafeLoader):
    _depth = 0

    def _enter(self) -> None:
        self._depth += 1
        if self._depth > MAX_YAML_DEPTH:
            mark = self.peek_event().start_mark
            raise ComposerError(None, None, f"nested deeper than {MAX_YAML_DEPTH} levels", mark)

    def compose_sequence_node(self, anchor):
        self._enter()
        try:
            return super().compose_sequence_node(anchor)
        finally:
            self._depth -= 1

    def compose_mapping_node(self, anchor):
        self._enter()
        try:
            return super().compose_mapping_node(anchor)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)  # keys are small: build them whole
            try:
                duplicate = key in seen
            except TypeError:
                raise UnhashableKeyError(key, node, key_node) from None
            if duplicate:
                raise DuplicateKeyError(key, node, key_node)
            seen.add(key)
        return super().construct_mapping(node, deep)


def load_yaml(text: str):
    """The document in `text` (raises yaml.YAMLError; the two key errors above among them)."""
    return yaml.load(text, Loader=UniqueKeyLoader)  # noqa: S506 (a SafeLoader subclass)
