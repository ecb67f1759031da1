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


MERGE_TAG = "tag:yaml.org,2002:merge"
#: the tags plain YAML resolves to; any other (``!!python/name:...``, ``!custom``) is refused
PLAIN_TAGS = {f"tag:yaml.org,2002:{t}" for t in ("str", "int", "float", "bool", "null", "map", "seq",
                                                   "merge", "timestamp")}


class _TooLarge(Exception):
    def __init__(self, node_mark):
        super().__init__("too many nodes")
        self.mark = node_mark


class _Counting:
    """Counts nodes as they are composed: a huge document is refused after :data:`MAX_NODES` of them,
    not after the whole parse."""

    nodes = 0

    def compose_node(self, parent, index):
        self.nodes += 1
        if self.nodes > MAX_NODES:
            raise _TooLarge(self.peek_event().start_mark)
        return super().compose_node(parent, index)


class _PythonLoader(_Counting, yaml.SafeLoader):
    """PyYAML's pure-Python safe loader (its constructor unused: nodes are converted here)."""


try:  # libyaml's parser, bundled in PyYAML's wheels: 5 to 20 times faster than the pure-Python scanner
    from yaml._yaml import CParser

    class _LibyamlLoader(_Counting, yaml.composer.Composer, CParser, yaml.resolver.Resolver):
        """libyaml's events composed into nodes by PyYAML's own composer and safe resolver (a 4.6 MB
        file of 2.3 million values is refused in 3 s instead of 15 s)."""

        def __init__(self, stream):
            CParser.__init__(self, stream)
            yaml.composer.Composer.__init__(self)
            yaml.resolver.Resolver.__init__(self)

    #: tried in turn: a text libyaml refuses is read by the pure-Python parser, whose verdict and message
    #: stand (it accepts some text libyaml does not, such as a flow mapping's ``goal:{x: 1}``)
    LOADERS = (_LibyamlLoader, _PythonLoader)
except ImportError:  # pragma: no cover - a PyYAML built without libyaml
    LOADERS = (_PythonLoader,)


def _compose(text: str, loader_class) -> list:
    loader = loader_class(text)
    try:
        nodes = []
        while loader.check_node():
            nodes.append(loader.get_node())
        return nodes
    finally:
        loader.dispose()


class _Converter:
    def __init__(self, source):
        self.source = source
        self.count = 0
        self.constructor = yaml.constructor.SafeConstructor()

    def error(self, node, message):
        line, col = _mark(node)
        return SpecError(message, self.source, line, col)

    def scalar(self, node):
        if node.tag not in PLAIN_TAGS:
            raise self.error(node, f"YAML tags such as {node.tag.replace('tag:yaml.org,2002:', '!!')[:40]!r} are "
                             "not allowed in a robot file; remove the tag")
        try:
            return self.constructor.construct_object(node)
        except yaml.YAMLError as exc:
            raise self.error(node, f"cannot read this value: {str(getattr(exc, 'problem', exc))[:80]}") from None

    def pairs(self, node, depth):
        """The (key node, value node) pairs of a mapping with YAML merge keys (``<<: *base``)
        expanded: keys given in the mapping win over merged ones, earlier merged mappings over later."""
        own = [(k, v) for k, v in node.value if k.tag != MERGE_TAG]
        merged = []
        for k, v in node.value:
            if k.tag != MERGE_TAG:
                continue
            sources = v.value if isinstance(v, yaml.SequenceNode) else [v]
            for src in sources:
                if not isinstance(src, yaml.MappingNode):
                    raise self.error(src, "a merge key (<<) takes a mapping or a list of mappings")
                if depth > 100:
                    raise self.error(src, "the document is nested more than 100 levels deep")
                self.count += 1 + len(src.value)  # merges through aliases count like their copies
                if self.count > MAX_NODES:
                    raise self.error(src, f"the document expands to more than {MAX_NODES} values "
                                     "(merge keys through aliases?); simplify it")
                merged.extend(self.pairs(src, depth + 1))
        taken, out = set(), []
        for k, v in own:
            out.append((k, v))
            if isinstance(k, yaml.ScalarNode):
                taken.add(k.value)
        for k, v in merged:
            if isinstance(k, yaml.ScalarNode) and k.value not in taken:
                taken.add(k.value)
                out.append((k, v))
        return out

    def convert(self, node, depth=0):
        self.count += 1
        if self.count > MAX_NODES:
            raise self.error(node, f"the document expands to more than {MAX_NODES} values "
                             "(an alias bomb?); remove the repeated aliases")
        if depth > 100:
            raise self.error(node, "the document is nested more than 100 levels deep")
        if node.tag not in PLAIN_TAGS:
            raise self.error(node, f"YAML tags such as {node.tag.replace('tag:yaml.org,2002:', '!!')[:40]!r} are "
                             "not allowed in a robot file; remove the tag")
        if isinstance(node, yaml.MappingNode):
            out = LocatedMap()
            out.mark = _mark(node)
            for key_node, value_node in self.pairs(node, depth):
                if not isinstance(key_node, yaml.ScalarNode):
                    raise self.error(key_node, "mapping keys must be plain names")
                key = self.scalar(key_node)
                if isinstance(key, (list, dict)) or key is None:
                    raise self.error(key_node, "mapping keys must be plain names")
                key = str(key) if not isinstance(key, str) else key
                if key in out:
                    first = out.key_marks[key]
                    raise self.error(key_node, f"duplicate key {key[:60]!r} (first defined at line {first[0]}); "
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
        return self.scalar(node)


def load_located(text: str, source: str):
    """Parse YAML text into Located maps and lists; raise :class:`SpecError` with positions."""
    if len(text.encode("utf-8", "replace")) > MAX_FILE_BYTES:
        raise SpecError(f"file is larger than {MAX_FILE_BYTES // 1_000_000} MB", source)
    try:
        for loader_class in LOADERS:
            try:
                nodes = _compose(text, loader_class)
                break
            except yaml.YAMLError:
                if loader_class is LOADERS[-1]:  # the last loader's error is the one reported
                    raise
    except _TooLarge as exc:
        raise SpecError(f"the document has more than {MAX_NODES} values; a robot file is far smaller", source,
                        exc.mark.line + 1, exc.mark.column + 1) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = (getattr(exc, "problem", None) or str(exc).splitlines()[0])[:120]
        line, col = (mark.line + 1, mark.column + 1) if mark else (None, None)
        raise SpecError(f"YAML syntax error: {problem}; fix the syntax at this position", source,
                        line, col) from None
    except RecursionError:
        raise SpecError("the YAML document is nested too deeply", source) from None
    except UnicodeEncodeError as exc:  # a lone surrogate in a text given to the API (files are decoded strictly)
        line = text.count("\n", 0, exc.start) + 1
        raise SpecError(f"unacceptable character #x{ord(text[exc.start]):04x}: not a Unicode character; remove it",
                        source, line, exc.start - text.rfind("\n", 0, exc.start)) from None
    nodes = [n for n in nodes if n is not None]
    if not nodes:
        raise SpecError("the file is empty; a robot file is a mapping with name, state and strata", source, 1, 1)
    if len(nodes) > 1:
        raise SpecError("the file holds several YAML documents; keep one", source, *_mark(nodes[1]))
    return _Converter(source).convert(nodes[0])
