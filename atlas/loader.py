"""Reading Atlas YAML files, resolving the class hierarchy, and the :class:`Atlas` itself.

Files come in *source levels*, lowest first:

0. the packaged classes (``atlas/classes/*.yaml``, located with
   :func:`importlib.resources.files` so they are found in an installed wheel);
1. the folders of the ``KNOWLEDGE_ATLAS_PATH`` environment variable
   (:data:`os.pathsep`-separated);
2. the ``extra_dirs`` given to :func:`load_atlas`.

A class defined at a higher level replaces the one of the same name below it
(logged at INFO); two definitions of one class at the same level are an error
naming both files. A class whose ``parent`` is its own name extends the
definition it replaces (``cup: {parent: cup, ...}`` in a user file tweaks the
packaged cup).

YAML is read with :class:`yaml.SafeLoader` only; nodes with a tag outside the
YAML core schema (``!!python/...``, local ``!tags``) are rejected before anything
is constructed.
"""

from __future__ import annotations

import functools
import importlib.resources
import logging
import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from atlas import schema
from atlas.errors import AtlasError
from atlas.schema import INVALID, ObjectClass
from knowledge.errors import UnknownNameError
from knowledge.maps.handling_prior import HandlingPrior

logger = logging.getLogger(__name__)

#: Environment variable naming extra class folders.
ENV_VAR = "KNOWLEDGE_ATLAS_PATH"
#: File name endings read from a folder.
SUFFIXES = (".yaml", ".yml")
#: Largest Atlas file read, bytes.
MAX_FILE_BYTES = 1 << 20

_TOP_KEYS = ("classes",)
_CORE = "tag:yaml.org,2002:"
_ALLOWED_TAGS = {_CORE + t for t in ("str", "int", "float", "bool", "null", "map", "seq", "merge")}


# --------------------------------------------------------------------------- files

@dataclass
class _File:
    """One Atlas file: where it is shown as coming from, and how to read it."""

    display: str
    level: int
    read: Any  # () -> bytes

    def __hash__(self) -> int:
        return id(self)


@dataclass
class _Doc:
    """A parsed file: its ``classes`` mapping and the line of every key path."""

    file: _File
    classes: dict[str, Any]
    lines: dict[tuple, int]

    def line(self, path: tuple) -> int | None:
        """Line of ``("classes",) + path``, or of its longest prefix that has one."""
        full = ("classes",) + tuple(path)
        while full:
            if full in self.lines:
                return self.lines[full]
            full = full[:-1]
        return self.lines.get((), None)


@dataclass
class _Def:
    """One definition of a class in one file."""

    name: str
    doc: _Doc
    fields: dict[str, Any]

    @property
    def level(self) -> int:
        return self.doc.file.level

    @property
    def source(self) -> str:
        return self.doc.file.display

    def __hash__(self) -> int:
        return id(self)


def _fmt_path(path: Sequence) -> str:
    out = ""
    for k in path:
        out += f"[{k}]" if isinstance(k, int) else (f".{k}" if out else str(k))
    return out


def _short_tag(tag: str) -> str:
    return "!!" + tag[len(_CORE):] if tag.startswith(_CORE) else tag


def _index(node: yaml.Node, path: tuple, lines: dict[tuple, int],
           errors: list[tuple[tuple, int, str, bool]], seen: set[int]) -> None:
    """Record the line of every key path under ``node``; collect tag and duplicate-key problems.

    Problems are ``(key path, line, message, fatal)``; a fatal one (a tag outside
    the core schema) means the document must not be constructed.
    """
    if id(node) in seen:
        return
    seen.add(id(node))
    if node.tag not in _ALLOWED_TAGS:
        errors.append((path, node.start_mark.line + 1,
                       f"YAML tag {_short_tag(node.tag)!r} is not allowed: Atlas files hold plain "
                       "data (mappings, lists, text, numbers, true/false)", True))
        return
    if isinstance(node, yaml.MappingNode):
        first: dict[str, int] = {}
        for k, v in node.value:
            if not isinstance(k, yaml.ScalarNode):
                errors.append((path, k.start_mark.line + 1, "mapping keys must be plain text", True))
                continue
            if k.tag not in _ALLOWED_TAGS:
                errors.append((path, k.start_mark.line + 1,
                               f"YAML tag {_short_tag(k.tag)!r} is not allowed", True))
                continue
            key = k.value
            line = k.start_mark.line + 1
            if key in first and k.tag != _CORE + "merge":
                errors.append((path + (key,), line,
                               f"duplicate key {key!r} (first at line {first[key]})", False))
                continue
            first[key] = line
            lines[path + (key,)] = line
            _index(v, path + (key,), lines, errors, seen)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            lines[path + (i,)] = item.start_mark.line + 1
            _index(item, path + (i,), lines, errors, seen)


def _parse(file: _File, errors: list[AtlasError]) -> _Doc | None:
    """Read and parse one file; ``None`` (with ``errors`` appended) when it cannot be used."""
    def fail(message: str, line: int | None = None, path: tuple = ()) -> None:
        errors.append(AtlasError(message, source=file.display, key_path=_fmt_path(path), line=line))

    try:
        data = file.read()
    except OSError as exc:
        fail(f"cannot read the file: {exc.strerror or exc}")
        return None
    if len(data) > MAX_FILE_BYTES:
        fail(f"file is {len(data)} bytes; Atlas files are at most {MAX_FILE_BYTES} bytes")
        return None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        fail(f"not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); "
             "save the file as UTF-8", line=data.count(b"\n", 0, exc.start) + 1)
        return None
    loader = yaml.SafeLoader(text)
    try:
        try:
            root = loader.get_single_node()
        except yaml.MarkedYAMLError as exc:
            mark = exc.problem_mark or exc.context_mark
            problem = " ".join(str(p) for p in (exc.context, exc.problem) if p)
            fail(f"YAML syntax error: {problem}", line=None if mark is None else mark.line + 1)
            return None
        except yaml.YAMLError as exc:
            fail(f"YAML error: {exc}")
            return None
        if root is None:
            fail("the file is empty; expected a mapping with the key 'classes'", line=1)
            return None
        lines: dict[tuple, int] = {(): root.start_mark.line + 1}
        problems: list[tuple[tuple, int, str, bool]] = []
        _index(root, (), lines, problems, set())
        for path, line, message, _ in problems:
            fail(message, line=line, path=path[1:] if path[:1] == ("classes",) else path)
        if any(fatal for *_, fatal in problems):
            return None
        try:
            value = loader.construct_document(root)
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            fail(f"YAML error: {getattr(exc, 'problem', None) or exc}",
                 line=None if mark is None else mark.line + 1)
            return None
    finally:
        loader.dispose()
    if not isinstance(value, dict):
        fail(f"expected a mapping with the key 'classes' at the top level, got {schema.got(value)}",
             line=lines[()])
        return None
    unknown = [key for key in value if key not in _TOP_KEYS]
    for key in unknown:
        fail(f"unknown top-level key {key!r}{schema.suggest(key, _TOP_KEYS)} "
             "(an Atlas file has the single key 'classes')", line=lines.get((str(key),)),
             path=(str(key),))
    if "classes" not in value:
        if unknown:
            return None
        fail("missing the top-level key 'classes' (a mapping of class name to fields)", line=lines[()])
        return None
    classes = value["classes"]
    if classes is None:
        classes = {}
    if not isinstance(classes, dict):
        fail(f"expected a mapping of class name to fields, got {schema.got(classes)}",
             line=lines.get(("classes",)), path=("classes",))
        return None
    return _Doc(file, classes, lines)


def _folder_files(path: Path, level: int, errors: list[AtlasError], what: str) -> list[_File]:
    """The Atlas files of a file or folder argument (sorted by name)."""
    if path.is_dir():
        found = sorted(p for p in path.iterdir() if p.suffix in SUFFIXES and p.is_file())
        return [_File(str(p), level, p.read_bytes) for p in found]
    if path.is_file():
        return [_File(str(path), level, path.read_bytes)]
    errors.append(AtlasError(f"no such file or folder ({what})", source=str(path)))
    return []


def _packaged_files() -> list[_File]:
    folder = importlib.resources.files("atlas") / "classes"
    found = sorted((p for p in folder.iterdir() if p.name.endswith(SUFFIXES) and p.is_file()),
                   key=lambda p: p.name)
    return [_File(str(p), 0, p.read_bytes) for p in found]


def env_dirs() -> list[str]:
    """The folders of :data:`ENV_VAR` (empty entries dropped)."""
    return [p for p in os.environ.get(ENV_VAR, "").split(os.pathsep) if p.strip()]


# --------------------------------------------------------------------------- resolution

@dataclass
class _Resolver:
    """Resolves definitions (merging ancestors) and collects errors."""

    defs: dict[str, list[_Def]]
    errors: list[AtlasError]
    done: dict[_Def, tuple[dict[str, Any], bool] | None] = field(default_factory=dict)
    parents: dict[_Def, _Def | None] = field(default_factory=dict)

    def report(self, d: _Def, path: tuple, message: str) -> None:
        self.errors.append(AtlasError(message, source=d.source, key_path=_fmt_path(path),
                                      line=d.doc.line(path)))

    def top(self, name: str) -> _Def | None:
        found = self.defs.get(name)
        return found[-1] if found else None

    def below(self, d: _Def) -> _Def | None:
        lower = [x for x in self.defs.get(d.name, []) if x.level < d.level]
        return lower[-1] if lower else None

    def parent_name(self, d: _Def) -> Any:
        if "parent" in d.fields:
            return d.fields["parent"]
        return None if d.name == schema.ROOT_CLASS else schema.ROOT_CLASS

    def chain(self, d: _Def) -> list[str]:
        out = []
        p = self.parents.get(d)
        while p is not None and len(out) < 100:
            out.append(p.name)
            p = self.parents.get(p)
        return out

    def resolve(self, d: _Def, stack: tuple[_Def, ...] = ()) -> tuple[dict[str, Any], bool] | None:
        """``(merged fields, ok)``, or ``None`` when the parent chain is broken.

        ``ok`` is false when the class or an ancestor had any error (then the
        whole-class checks are skipped for descendants, not to repeat them).
        """
        if d in self.done:
            return self.done[d]
        self.done[d] = None  # in progress (and stays None if the chain is broken)
        pname = self.parent_name(d)
        if pname is INVALID:
            return None  # reported by validate_class
        base: dict[str, Any] = {}
        parent_ok = True
        pdef: _Def | None = None
        if pname is not None:
            pdef = self.below(d) if pname == d.name else self.top(pname)
            if pdef is None:
                msg = (f"class {d.name!r} cannot be its own parent" if pname == d.name
                       else f"unknown parent class {pname!r}{schema.suggest(pname, self.defs)}")
                self.report(d, (d.name, "parent"), msg)
                return None
            if pdef in stack:
                cycle = [x.name for x in stack[stack.index(pdef):]] + [d.name, pdef.name]
                self.report(d, (d.name, "parent"), f"inheritance cycle: {' -> '.join(cycle)}")
                return None
            res = self.resolve(pdef, stack + (d,))
            if res is None:
                return None  # reported at the ancestor
            base, parent_ok = res
        self.parents[d] = pdef
        merged = schema.merge(base, d.fields)
        ok = parent_ok and not schema.has_invalid(d.fields)
        if parent_ok:
            n = len(self.errors)
            schema.check_resolved(d.name, merged, self.chain(d),
                                  lambda path, msg: self.report(d, path, msg))
            ok = ok and len(self.errors) == n
        self.done[d] = (merged, ok)
        return self.done[d]


def _collect(levels: Sequence[Sequence[_File]]) -> tuple[dict[str, ObjectClass], list[_File],
                                                          list[AtlasError]]:
    """Parse, check and resolve the files of every level; ``(classes, files, errors)``."""
    errors: list[AtlasError] = []
    defs: dict[str, list[_Def]] = {}
    files: list[_File] = []
    for level_files in levels:
        seen_here: dict[str, _Def] = {}
        for f in level_files:
            files.append(f)
            doc = _parse(f, errors)
            if doc is None:
                continue
            for cname, raw in doc.classes.items():
                def report(path: tuple, msg: str, doc: _Doc = doc) -> None:
                    errors.append(AtlasError(msg, source=doc.file.display, key_path=_fmt_path(path),
                                             line=doc.line(path)))
                if not isinstance(cname, str) or not schema.NAME_RE.match(cname):
                    report((str(cname),), "class names are lower case letters, digits and '_' "
                                          f"(e.g. milk_carton), got {schema.got(cname)}")
                    continue
                fields = schema.validate_class(cname, raw, report)
                if fields is None:
                    continue
                d = _Def(cname, doc, fields)
                if cname in seen_here:
                    other = seen_here[cname]
                    where = other.source + (f":{other.doc.line((cname,))}" if other.doc.line((cname,)) else "")
                    report((cname,), f"class {cname!r} is defined twice at the same source level: "
                                     f"here and in {where}")
                    continue
                seen_here[cname] = d
                lower = defs.get(cname)
                if lower:
                    logger.info("Atlas class %r from %s replaces the one from %s",
                                cname, d.source, lower[-1].source)
                defs.setdefault(cname, []).append(d)
    resolver = _Resolver(defs, errors)
    classes: dict[str, ObjectClass] = {}
    for name in sorted(defs):
        d = defs[name][-1]
        res = resolver.resolve(d)
        if res is None or not res[1]:
            continue
        merged, _ = res
        pdef = resolver.parents.get(d)
        classes[name] = schema.build_class(name, None if pdef is None else pdef.name, merged, d.source)
    return classes, files, errors


def _sort_key(err: AtlasError, order: dict[str, int]) -> tuple:
    return (order.get(err.source or "", -1), err.line or 0)


# --------------------------------------------------------------------------- the Atlas

class Atlas(Mapping[str, ObjectClass]):
    """An immutable set of resolved object classes.

    ``atlas["cup"]`` is the :class:`~atlas.schema.ObjectClass`; ``"cup" in atlas``,
    ``len(atlas)`` and iteration (sorted names) work as for a mapping. Unknown
    names raise :class:`~knowledge.errors.UnknownNameError` (a ``KeyError``)
    naming the nearest known ones.

    Build one with :func:`load_atlas` or :func:`default_atlas`.
    """

    def __init__(self, classes: Mapping[str, ObjectClass], files: Sequence[str] = ()):
        self._classes = dict(sorted(classes.items()))
        self._files = tuple(files)

    def __getitem__(self, name: str) -> ObjectClass:
        try:
            return self._classes[name]
        except (KeyError, TypeError):
            near = schema.near_names(name, self._classes)
            hint = f"; did you mean {', '.join(repr(n) for n in near)}?" if near else ""
            raise UnknownNameError(f"unknown object class {name!r}{hint} "
                                   f"({len(self._classes)} classes known; see `knowledge atlas check --json`)"
                                   ) from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._classes)

    def __len__(self) -> int:
        return len(self._classes)

    def __contains__(self, name: object) -> bool:
        return name in self._classes

    def __repr__(self) -> str:
        return f"Atlas({len(self)} classes from {len(self._files)} files)"

    def names(self, *, concrete: bool | None = None) -> tuple[str, ...]:
        """Class names, sorted; ``concrete=True`` / ``False``: only concrete / abstract ones."""
        return tuple(n for n, c in self._classes.items() if concrete is None or c.abstract != concrete)

    def files(self) -> tuple[str, ...]:
        """The files read, lowest source level first."""
        return self._files

    def registration_prior(self, class_name: str | None,
                           grasp: str | None = None) -> HandlingPrior | None:
        """The priors an object of ``class_name`` is registered with (its default state).

        The one registration rule of every command that learns (the Working
        Memory, ``knowledge analyze``): the class's default state, the grasp the
        scene or the recording names (the class's first grasp when the Atlas does
        not know it for the class, with a warning).

        Returns
        -------
        HandlingPrior or None
            The default state's prior; its ``alternatives`` are the class's
            other states (what a confirmed state change switches to).
            ``None`` for a class the Atlas does not know (logged at INFO: the
            commands check scene files first), and for an abstract class without states.
        """
        if class_name is None or class_name not in self:
            if class_name is not None:  # the commands warn (analyze) or refuse (replay) already
                logger.info("class %r is not in the Atlas: no priors", class_name)
            return None
        cls = self[class_name]
        if not cls.state_names:
            return None
        try:
            cls.prior(None, grasp)
        except UnknownNameError:  # a grasp the Atlas does not know for the class
            logger.warning("grasp %r is not a grasp of Atlas class %r: its priors use the class's "
                           "first grasp", grasp, class_name)
            grasp = None
        prior = cls.prior(None, grasp)
        others = tuple(cls.prior(name, grasp) for name in cls.state_names if name != prior.state)
        return replace(prior, alternatives=others)

    def ancestors(self, name: str) -> list[str]:
        """Parent chain of ``name``, nearest first (``["container", "object"]`` for ``cup``)."""
        out: list[str] = []
        parent = self[name].parent
        while parent is not None and parent not in out:
            out.append(parent)
            parent = self[parent].parent
        return out

    def is_a(self, name: str, ancestor: str) -> bool:
        """Whether class ``name`` is ``ancestor`` or descends from it (both must be known)."""
        self[ancestor]
        return name == ancestor or ancestor in self.ancestors(name)

    def children(self, name: str) -> tuple[str, ...]:
        """Direct children of ``name``, sorted."""
        self[name]
        return tuple(n for n, c in self._classes.items() if c.parent == name)

    def source(self, name: str) -> str:
        """The file class ``name`` was defined in."""
        return self[name].source

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe: ``{"files": [...], "classes": {name: ObjectClass.to_dict()}}``."""
        return {"files": list(self._files),
                "classes": {n: c.to_dict() for n, c in self._classes.items()}}


def _levels(extra: Iterable[str | os.PathLike], *, include_packaged: bool, use_env: bool,
            errors: list[AtlasError]) -> list[list[_File]]:
    levels: list[list[_File]] = []
    levels.append(_packaged_files() if include_packaged else [])
    env_files: list[_File] = []
    if use_env:
        for d in env_dirs():
            env_files += _folder_files(Path(d), 1, errors, f"in ${ENV_VAR}")
    levels.append(env_files)
    extra_files: list[_File] = []
    seen: set[str] = set()
    for d in extra:
        for f in _folder_files(Path(d), 2, errors, "Atlas folder"):
            key = os.path.realpath(f.display)
            if key not in seen:
                seen.add(key)
                extra_files.append(f)
    levels.append(extra_files)
    return levels


def _run(extra: Iterable[str | os.PathLike], *, include_packaged: bool,
         use_env: bool) -> tuple[Atlas, list[AtlasError]]:
    errors: list[AtlasError] = []
    levels = _levels(extra, include_packaged=include_packaged, use_env=use_env, errors=errors)
    classes, files, more = _collect(levels)
    order = {f.display: i for i, f in enumerate(files)}
    errors += sorted(more, key=lambda e: _sort_key(e, order))
    return Atlas(classes, [f.display for f in files]), errors


def load_atlas(extra_dirs: Iterable[str | os.PathLike] = (), *, include_packaged: bool = True,
               use_env: bool = True) -> Atlas:
    """Load the Atlas: packaged classes, ``$KNOWLEDGE_ATLAS_PATH`` and ``extra_dirs``.

    Parameters
    ----------
    extra_dirs : iterable of path-like
        Folders of ``*.yaml`` / ``*.yml`` class files (or single files); they
        form the highest source level.
    include_packaged : bool
        Whether to read the classes shipped in ``atlas/classes``.
    use_env : bool
        Whether to read the folders of :data:`ENV_VAR`.

    Returns
    -------
    Atlas

    Raises
    ------
    AtlasError
        The first problem found (:func:`check_files` lists them all).
    """
    atlas, errors = _run(extra_dirs, include_packaged=include_packaged, use_env=use_env)
    if errors:
        if len(errors) > 1:
            logger.debug("Atlas: %d problems; raising the first", len(errors))
        raise errors[0]
    return atlas


def check_files(paths: Iterable[str | os.PathLike], *, include_packaged: bool = True,
                use_env: bool = False) -> list[AtlasError]:
    """Every problem of the given class files, checked together.

    Parameters
    ----------
    paths : iterable of path-like
        Files or folders of ``*.yaml``; they form one source level above the
        packaged classes (so they may extend or replace them).
    include_packaged : bool
        Whether the packaged classes are available as parents.
    use_env : bool
        Whether the :data:`ENV_VAR` folders are read too.

    Returns
    -------
    list of AtlasError
        Empty when everything is valid; in file order, then line order.
    """
    return _run(paths, include_packaged=include_packaged, use_env=use_env)[1]


def check_atlas(extra_dirs: Iterable[str | os.PathLike] = (), *, include_packaged: bool = True,
                use_env: bool = True) -> tuple[Atlas, list[AtlasError]]:
    """:func:`load_atlas` without raising: the valid classes and every problem."""
    return _run(extra_dirs, include_packaged=include_packaged, use_env=use_env)


@functools.lru_cache(maxsize=8)
def _default(env: str) -> Atlas:
    return load_atlas()


def default_atlas() -> Atlas:
    """The packaged classes plus the ``$KNOWLEDGE_ATLAS_PATH`` folders, loaded once.

    The cache is keyed on the variable's value, so changing it gives a fresh
    Atlas (files edited in place are not re-read).

    Raises
    ------
    AtlasError
        See :func:`load_atlas`.
    """
    return _default(os.environ.get(ENV_VAR, ""))
