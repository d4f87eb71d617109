"""Reading untrusted YAML (scene specs, configs) within the documented resource limits.

``read_yaml`` refuses what is not a regular file, reads at most the size limit plus one byte
(so ``/dev/zero`` or a huge file is refused at once), decodes UTF-8 and parses with
``BoundedLoader``: PyYAML's safe constructor and resolver over libyaml's C parser (PyYAML's
own pure-Python scanner where libyaml is missing), with a composer of our own that

- counts the nodes it composes and refuses above ``max_yaml_nodes``, so the cost of a file
  is bounded by the limit and not by its size: a 4-million-element list stops after the
  first ``max_yaml_nodes`` elements. The C scanner keeps the cost per byte small (a 16 MB
  comment, blank run or scalar is scanned in well under a second, where the Python scanner
  needs tens of seconds);
- rejects duplicate and unhashable mapping keys instead of keeping the last one or crashing;
- counts alias uses while composing, as expanded (an alias of a node that itself holds
  aliases counts those again), and refuses above ``max_yaml_aliases``, so a billion-laughs
  bomb stops after a few hundred events instead of expanding;
- refuses mappings and lists nested deeper than ``max_nesting_depth`` before recursing;
- refuses an alias to a mapping or list that contains it (``&a [*a]``): such a document
  would build a structure that holds itself, on which any walk over it never ends;
- reports a value its constructor cannot build (a 5000-digit integer, ``2001-02-30``,
  ``!!int abc``) as a YAML error at its line instead of a bare ``ValueError``.

Every failure is the caller's ``DemoBridgeError`` (built by ``error``) or a
``ResourceLimitError``, naming the file and the line. ``shorten`` and ``cap_problems`` keep
the messages about bad values short (``max_value_chars``, ``max_problems_listed``).
"""

from __future__ import annotations

import os
import reprlib
import stat
from collections.abc import Callable, Hashable, Sequence
from pathlib import Path
from typing import Any

import yaml

from demobridge_env.errors import DemoBridgeError, ResourceLimitError
from demobridge_env.limits import check_file_size, limit_hint, limits

# What any reader of a file (YAML, meshes through trimesh and qhull) may raise on hostile
# input; the loaders turn these into their own error at the boundary. qhull's QhullError is a
# RuntimeError.
FILE_ERRORS: tuple[type[Exception], ...] = (
    OverflowError, RecursionError, MemoryError, RuntimeError, NotImplementedError, OSError,
    UnicodeError,
)  # fmt: skip
# ... and what PyYAML's constructors raise besides YAMLError (``!!int abc``, ``2001-02-30``).
_CONSTRUCTOR_ERRORS: tuple[type[Exception], ...] = (
    ValueError, TypeError, KeyError, AttributeError, IndexError, OverflowError,
)  # fmt: skip
_PARSE_ERRORS = FILE_ERRORS + _CONSTRUCTOR_ERRORS
# libyaml refuses flow collections nested over 1000 deep itself, while scanning ahead.
_LIBYAML_DEPTH_PROBLEM = "exceeded maximum nesting depth"
_LIBYAML_MAX_DEPTH = 1000


def _where(source: str, mark: yaml.Mark | None) -> str:
    return f"{source}:{mark.line + 1}:{mark.column + 1}" if mark is not None else source


class _PythonParser(yaml.reader.Reader, yaml.scanner.Scanner, yaml.parser.Parser):
    """PyYAML's pure-Python reader, scanner and parser (where libyaml is missing)."""

    def __init__(self, stream: str) -> None:
        yaml.reader.Reader.__init__(self, stream)
        yaml.scanner.Scanner.__init__(self)
        yaml.parser.Parser.__init__(self)


def _parser_class() -> type:
    """libyaml's parser (the same events, from C; it rejects control characters as well)."""
    try:
        from yaml._yaml import CParser
    except ImportError:  # a PyYAML built without libyaml
        return _PythonParser
    return CParser


_Parser: Any = _parser_class()


class BoundedLoader(
    yaml.composer.Composer, _Parser, yaml.constructor.SafeConstructor, yaml.resolver.Resolver
):
    """A safe loader bounded in nodes, alias expansion and nesting, strict about mapping keys.

    The composer's methods come first, so the parser (C or Python) only hands out events.
    """

    def __init__(self, stream: str, source: str = "<memory>") -> None:
        _Parser.__init__(self, stream)
        yaml.composer.Composer.__init__(self)
        yaml.constructor.SafeConstructor.__init__(self)
        yaml.resolver.Resolver.__init__(self)
        self.source = source
        self._max_aliases = limits().max_yaml_aliases
        self._max_depth = limits().max_nesting_depth
        self._max_nodes = limits().max_yaml_nodes
        self._nodes = 0
        self._alias_uses = 0
        self._depth = 0
        self._inner_uses: dict[int, int] = {}  # id(node) -> alias uses inside it, expanded
        self._open: set[str] = set()  # anchors of the collections being composed

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node | None:
        self._nodes += 1
        if self._nodes > self._max_nodes:
            raise ResourceLimitError(
                f"{_where(self.source, self.peek_event().start_mark)}: more than "
                f"{self._max_nodes:,} YAML nodes (values, lists and mappings) "
                f"({limit_hint('max_yaml_nodes')})"
            )
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            target = self.anchors.get(event.anchor)
            if event.anchor in self._open:
                raise yaml.composer.ComposerError(
                    None, None, f"alias *{str(event.anchor)[:20]} is inside the list or mapping "
                    "it refers to",
                    event.start_mark,
                )  # fmt: skip
            if target is not None:
                self._alias_uses += 1 + self._inner_uses.get(id(target), 0)
                if self._alias_uses > self._max_aliases:
                    raise ResourceLimitError(
                        f"{_where(self.source, event.start_mark)}: more than "
                        f"{self._max_aliases:,} alias uses once expanded "
                        f"({limit_hint('max_yaml_aliases')})"
                    )
            return super().compose_node(parent, index)
        collection = self.check_event(yaml.SequenceStartEvent, yaml.MappingStartEvent)
        if collection and self._depth >= self._max_depth:
            raise ResourceLimitError(
                f"{_where(self.source, self.peek_event().start_mark)}: mappings and lists "
                f"nested deeper than {self._max_depth} ({limit_hint('max_nesting_depth')})"
            )
        before = self._alias_uses
        anchor = self.peek_event().anchor if collection else None
        self._depth += collection
        if anchor is not None:
            self._open.add(anchor)
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= collection
            self._open.discard(anchor or "")
        if self._alias_uses > before:
            self._inner_uses[id(node)] = self._alias_uses - before
        return node

    def construct_object(self, node: yaml.Node, deep: bool = False) -> Any:
        try:
            return super().construct_object(node, deep=deep)
        except _CONSTRUCTOR_ERRORS as exc:
            tag = node.tag.rpartition(":")[2] or node.tag
            raise yaml.constructor.ConstructorError(
                None, None, f"cannot read this {tag} value ({shorten_text(str(exc))})",
                node.start_mark,
            ) from exc  # fmt: skip

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            problem = None
            if not isinstance(key, Hashable):
                problem = f"found an unhashable key ({type(key).__name__})"
            elif key in seen:
                problem = f"found duplicate key {shorten(key)}"
            if problem is not None:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping", node.start_mark, problem, key_node.start_mark
                )
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def parse_yaml(text: str, source: str, error: Callable[[str], DemoBridgeError]) -> Any:
    """Parse one YAML document with ``BoundedLoader``; any failure is ``error(message)``."""
    loader = None
    try:
        loader = BoundedLoader(text, source)  # its reader rejects control characters already
        return loader.get_single_data()
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc)
        if problem == _LIBYAML_DEPTH_PROBLEM:  # its scanner reads ahead of our depth check
            raise ResourceLimitError(
                f"{_where(source, mark)}: mappings and lists nested deeper than "
                f"{min(limits().max_nesting_depth, _LIBYAML_MAX_DEPTH)} "
                f"({limit_hint('max_nesting_depth')}; libyaml stops at {_LIBYAML_MAX_DEPTH})"
            ) from exc
        raise error(f"{_where(source, mark)}: YAML syntax error: {shorten_text(problem)}") from exc
    except _PARSE_ERRORS as exc:
        raise error(
            f"{source}: cannot parse the YAML ({type(exc).__name__}: {shorten_text(str(exc))})"
        ) from exc
    finally:
        if loader is not None:
            loader.dispose()


def read_text(
    path: Path, limit_name: str, what: str, error: Callable[[str], DemoBridgeError]
) -> str:
    """A regular file's UTF-8 text, refused above ``limits().<limit_name>`` bytes."""
    limit = getattr(limits(), limit_name)
    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode):
            raise error(f"{path}: cannot read the file: not a regular file")
        check_file_size(path, info.st_size, limit_name, what)
        with open(path, "rb") as handle:
            data = handle.read(limit + 1)  # the file may have grown since the stat
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the path
        raise error(f"{path}: cannot read the file: {shorten_text(str(exc))}") from exc
    check_file_size(path, len(data), limit_name, what)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (byte {exc.start}: {exc.reason})") from exc


def read_yaml(
    path: Path, limit_name: str, what: str, error: Callable[[str], DemoBridgeError]
) -> Any:
    """Read and parse a YAML file within the limits; see the module docstring."""
    return parse_yaml(read_text(path, limit_name, what, error), str(path), error)


def _value_repr() -> reprlib.Repr:
    chars = limits().max_value_chars
    return reprlib.Repr(maxlevel=3, maxdict=4, maxlist=6, maxtuple=6, maxset=6,
                        maxstring=chars, maxlong=40, maxother=chars)  # fmt: skip


def shorten_text(text: str) -> str:
    """``text`` cut to ``max_value_chars`` characters."""
    chars = limits().max_value_chars
    return text if len(text) <= chars else text[: max(chars - 3, 1)] + "..."


def shorten(value: Any) -> str:
    """A short repr of a value read from a file (``max_value_chars``), safe on huge ones."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 128:
        return f"<an integer of about {int(value.bit_length() * 0.30103)} digits>"
    return shorten_text(_value_repr().repr(value))


def cap_problems(problems: Sequence[str], total: int | None = None) -> list[str]:
    """The first ``max_problems_listed`` problems, then ``... and N more`` if any were cut.

    ``total`` is how many problems there were, when more were found than kept.
    """
    listed = limits().max_problems_listed
    total = len(problems) if total is None else total
    shown = list(problems[:listed])
    if total > len(shown):
        shown.append(f"... and {total - len(shown):,} more problem(s) (max_problems_listed)")
    return shown
