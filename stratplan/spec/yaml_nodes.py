"""YAML loading that keeps line and column of every value, refuses duplicate keys and bounds aliases."""
from __future__ import annotations

import yaml

from ..errors import SpecError

__all__ = ["Located", "LocatedMap", "LocatedList", "load_located", "MAX_NODES", "MAX_FILE_BYTES"]

MAX_NODES = 200_000
MAX_FILE_BYTES = 5_000_000


class Located:
    """Mixin: ``mark`` is (line, column), 1-based, of the value in the file."""

    mark: tuple[int, int] = (None, None)


class LocatedMap(dict, Located):
    """A mapping whose ``key_marks[key]`` and ``value_marks[key]`` give positions."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.key_marks: dict = {}
        self.value_marks: dict = {}


class LocatedList(list, Located):
    """A sequence whose ``marks[i]`` gives the position of item i."""

    def __init__(self, *a):
        super().__init__(*a)
        self.marks: list = []


def _mark(node):
    m = node.start_mark
    return (m.line + 1, m.column + 1)


class _Converter:
    def __init__(self, source):
        self.source = source
        self.count = 0
        self.constructor = yaml.constructor.SafeConstructor()

    def error(self, node, message):
        line, col = _mark(node)
        return SpecError(message, self.source, line, col)

    def convert(self, node, depth=0):
        self.count += 1
        if self.count > MAX_NODES:
            raise self.error(node, f"the document expands to more than {MAX_NODES} values "
                             "(an alias bomb?); remove the repeated aliases")
        if depth > 100:
            raise self.error(node, "the document is nested more than 100 levels deep")
        if isinstance(node, yaml.MappingNode):
            out = LocatedMap()
            out.mark = _mark(node)
            for key_node, value_node in node.value:
                if not isinstance(key_node, yaml.ScalarNode):
                    raise self.error(key_node, "mapping keys must be plain names")
                key = self.constructor.construct_object(key_node)
                if isinstance(key, (list, dict)) or key is None:
                    raise self.error(key_node, "mapping keys must be plain names")
                key = str(key) if not isinstance(key, str) else key
                if key in out:
                    first = out.key_marks[key]
                    raise self.error(key_node, f"duplicate key {key!r} (first defined at line {first[0]}); "
                                     "keep one of them")
                out.key_marks[key] = _mark(key_node)
                out.value_marks[key] = _mark(value_node)
                out[key] = self.convert(value_node, depth + 1)
            return out
        if isinstance(node, yaml.SequenceNode):
            out = LocatedList()
            out.mark = _mark(node)
            for item in node.value:
                out.marks.append(_mark(item))
                out.append(self.convert(item, depth + 1))
            return out
        try:
            return self.constructor.construct_object(node)
        except yaml.YAMLError as exc:
            raise self.error(node, f"cannot read this value: {getattr(exc, 'problem', exc)}") from None


def load_located(text: str, source: str):
    """Parse YAML text into Located maps and lists; raise :class:`SpecError` with positions."""
    if len(text.encode("utf-8", "replace")) > MAX_FILE_BYTES:
        raise SpecError(f"file is larger than {MAX_FILE_BYTES // 1_000_000} MB", source)
    try:
        nodes = list(yaml.compose_all(text, Loader=yaml.SafeLoader))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        line, col = (mark.line + 1, mark.column + 1) if mark else (None, None)
        raise SpecError(f"YAML syntax error: {problem}; fix the syntax at this position", source,
                        line, col) from None
    except RecursionError:
        raise SpecError("the YAML document is nested too deeply", source) from None
    nodes = [n for n in nodes if n is not None]
    if not nodes:
        raise SpecError("the file is empty; a robot file is a mapping with name, state and strata", source, 1, 1)
    if len(nodes) > 1:
        raise SpecError("the file holds several YAML documents; keep one", source, *_mark(nodes[1]))
    return _Converter(source).convert(nodes[0])
