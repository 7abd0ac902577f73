"""Build the student release: ``python -m autograder release OUT [--hw HW,...]``.

The repository is the instructors' copy: it holds the reference solutions and the hidden tests
next to the handouts. The release is what students get, a repository of its own:

```
OUT/
  README.md, requirements.txt, pyproject.toml, Makefile, .ci/run, .gitignore
  assignments/HW/       the handouts, generated from solutions/ (stubs, no worked answers)
  rlcourse/             the shared library
  autograder/           the grader that ``check`` runs: grader/ and child/ (no course/: handouts, bundle, batch)
  autograder/HW/        the visible graded tests only, with the probes and helpers they use
  lectures/             the notes of the released assignments, worked answers removed, their figures
  tests/                the release's own checks (``make test``): handouts import, ``check`` runs
```

Graded test modules mix visible and hidden tests, so they are not copied but *pruned*: every
graded test whose visibility is not ``visible`` is removed, and with it every module-level
definition (helper, constant, import, entry of a string-keyed table such as ``CHECKS``) that only
removed code used. The assignment's helper modules (``references.py``, ...) and ``probes.py`` are
pruned the same way, keeping what the remaining tests reach (probes by name, helpers by import).
A helper nothing reaches is left out. ``autograder/HW/hidden.json`` keeps only the number of hidden
points and the student functions that only hidden tests exercise, so ``check`` can still say so.

Nothing is read from ``assignments/`` either: the handouts are generated from ``solutions/`` here,
after checking that ``assignments/`` is in sync (a stale handout refuses the release).
"""

from __future__ import annotations

import ast
import importlib
import json
import re
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from autograder.course import handouts
from autograder.grader import probeset

REPO = Path(__file__).resolve().parents[2]

RELEASED_ROLES = ("grader", "child")
"""the folders of ``autograder/`` that ``check`` runs through, shipped whole with the top-level modules
(the CLI and ``api``); ``autograder/course/`` reads ``solutions/`` or the hidden tests and stays here"""
TEMPLATES = Path(__file__).resolve().parent / "templates" / "release"
"""the release's own files (README, Makefile, CI script, .gitignore, its tests), laid out as in the
release and copied as they are; ``README.md`` is filled in with ``str.format`` (``{rows}``, ``{hw}``)"""
SKIP = shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache", ".ruff_cache")
LECTURE = re.compile(r"^(?P<num>\d+)_[\w-]+\.md$")
LINK = re.compile(r"\]\((?P<path>[^)\s]+)\)")


class ReleaseError(ValueError):
    """The release cannot be built (unknown assignment, stale handouts, OUT not empty); one line."""


# ---- pruning a module ------------------------------------------------------------------------------
@dataclass
class _Stmt:
    node: ast.stmt
    start: int
    """first line (1-based), decorators included"""
    end: int
    defines: set[str] = field(default_factory=set)
    uses: set[str] = field(default_factory=set)
    strings: set[str] = field(default_factory=set)
    root: bool = False
    doc_of: int | None = None
    """index of the assignment this attribute docstring documents"""
    table: list[tuple[str, ast.expr, ast.expr]] | None = None
    """(key, key node, value node) of a module-level ``NAME = {"key": value, ...}`` table"""


@dataclass
class Pruned:
    """The pruned text of one module and what it still needs from the assignment's other modules."""

    text: str
    kept: set[str]
    """names the pruned module still defines"""
    strings: set[str]
    """identifier-like string constants of the kept code (probe names are referenced this way)"""
    imports: dict[str, set[str] | None]
    """assignment-local module -> names the kept code takes from it (None: the whole module)"""
    empty: bool
    """nothing but a docstring and imports is left"""


def _names(node: ast.AST) -> set[str]:
    return {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}


def _strings(node: ast.AST) -> set[str]:
    return {n.value for n in ast.walk(node) if isinstance(n, ast.Constant) and isinstance(n.value, str)
            and n.value.isidentifier()}  # fmt: skip


def _targets(node: ast.AST) -> set[str]:
    if isinstance(node, ast.Name):
        return {node.id}
    if isinstance(node, (ast.Tuple, ast.List)):
        return set().union(*(_targets(e) for e in node.elts)) if node.elts else set()
    if isinstance(node, ast.Starred):
        return _targets(node.value)
    return set()


def _statements(tree: ast.Module) -> list[_Stmt]:
    out: list[_Stmt] = []
    for i, node in enumerate(tree.body):
        start = min([node.lineno, *(d.lineno for d in getattr(node, "decorator_list", []))])
        st = _Stmt(node, start, node.end_lineno or node.lineno)
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            st.defines = {(a.asname or a.name.split(".")[0]) for a in node.names if a.name != "*"}
            st.root = isinstance(node, ast.ImportFrom) and node.module == "__future__"
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            st.defines = {node.name}
            st.uses, st.strings = _names(node) - {node.name}, _strings(node)
        elif isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            st.defines = set().union(*(_targets(t) for t in targets))
            value = node.value
            st.uses = set().union(*(_names(t) - _targets(t) for t in targets))
            if isinstance(node, ast.AnnAssign):
                st.uses |= _names(node.annotation)
            if isinstance(node, ast.AugAssign):
                st.uses |= st.defines
            if (isinstance(value, ast.Dict) and value.keys and len(st.defines) == 1
                    and all(isinstance(k, ast.Constant) and isinstance(k.value, str) for k in value.keys)):
                st.table = [(k.value, k, v) for k, v in zip(value.keys, value.values)]  # type: ignore[union-attr]
            elif value is not None:
                st.uses |= _names(value)
                st.strings = _strings(value)
            st.root = any(n.startswith("__") and n.endswith("__") for n in st.defines) or not st.defines
        elif (isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str)
              and i > 0 and isinstance(tree.body[i - 1], (ast.Assign, ast.AnnAssign))):  # fmt: skip
            st.doc_of = i - 1
        else:  # docstrings, expressions, if/try/with blocks: kept, and what they use is kept
            st.root = True
            st.uses, st.strings = _names(node), _strings(node)
            st.defines = {n.id for n in ast.walk(node) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store)}
        out.append(st)
    return out


def _local_module(node: ast.stmt, hw: str, local: set[str]) -> list[tuple[str, str | None, str]]:
    """(module, name or None for the module itself, bound alias) for imports of this assignment's
    own modules: ``from .references import x``, ``from autograder.HW import references as ref``,
    ``import references`` (a child-side helper imported by its bare name)."""
    found = []
    if isinstance(node, ast.ImportFrom):
        mod = node.module or ""
        base = mod.split(".")[-1] if mod else ""
        full = f"autograder.{hw}"
        if (node.level == 1 and not mod) or (node.level == 0 and mod == full):
            found += [(a.name, None, a.asname or a.name) for a in node.names if a.name in local]
        elif (node.level == 1 and mod in local) or (node.level == 0 and (mod == f"{full}.{base}" or mod == base)
                                                     and base in local):  # fmt: skip
            found += [(base, a.name, a.asname or a.name) for a in node.names]
    elif isinstance(node, ast.Import):
        for a in node.names:
            parts = a.name.split(".")
            if parts[-1] in local and (a.name == parts[-1] or a.name == f"autograder.{hw}.{parts[-1]}"):
                found.append((parts[-1], None, a.asname or a.name))
    return found


def prune(text: str, roots: set[str], drop: set[str], hw: str = "", local: set[str] | frozenset = frozenset(),
          extra_strings: set[str] | frozenset = frozenset()) -> Pruned:
    """Keep what ``roots`` (names defined in ``text``) and the module's own top-level code reach.

    ``drop``: names to remove whatever uses them (the hidden tests). ``local``: names of the
    assignment's other modules, whose imports are reported in :attr:`Pruned.imports`. ``extra_strings``:
    names other modules reference by string (``sub.probe("name")``), kept as roots where defined.
    """
    tree = ast.parse(text)
    stmts = _statements(tree)
    lines = text.splitlines(keepends=True)
    defined_by: dict[str, list[int]] = {}
    for i, st in enumerate(stmts):
        for n in st.defines:
            defined_by.setdefault(n, []).append(i)
    used_anywhere = set().union(*(st.uses for st in stmts)) | set().union(*(st.strings for st in stmts))
    for st in stmts:
        if st.table:
            for _, _, v in st.table:
                used_anywhere |= _names(v) | _strings(v)
    keep: set[int] = set()
    live: dict[int, set[str]] = {}  # table statement -> live keys

    def wanted(i: int) -> bool:
        st = stmts[i]
        if st.defines & drop:
            return False
        if st.root:
            return True
        if st.defines & (roots | extra_strings):
            return True
        # an import nothing in the module uses is there for its side effect (registering envs...)
        return isinstance(st.node, (ast.Import, ast.ImportFrom)) and not (st.defines & used_anywhere)

    frontier = [i for i in range(len(stmts)) if stmts[i].doc_of is None and wanted(i)]
    keep.update(frontier)
    while True:
        need: set[str] = set()
        strings: set[str] = set()
        for i in keep:
            need |= stmts[i].uses
            strings |= stmts[i].strings
            for key, _, v in stmts[i].table or []:
                if key in live.get(i, set()):
                    need |= _names(v)
                    strings |= _strings(v)
        changed = False
        for i, st in enumerate(stmts):
            if st.doc_of is not None or st.defines & drop:
                continue
            if i not in keep and st.defines & (need | strings):
                keep.add(i)
                changed = True
            if i in keep and st.table:
                others = set().union(*(o.strings for j, o in enumerate(stmts) if j != i))
                want = {k for k, _, _ in st.table if k in strings or k not in others}
                if want - live.get(i, set()):
                    live[i] = live.get(i, set()) | want
                    changed = True
        if not changed:
            break
    for i, st in enumerate(stmts):  # attribute docstrings follow their assignment
        if st.doc_of is not None and st.doc_of in keep:
            keep.add(i)

    need = set()
    all_strings: set[str] = set()
    for i in keep:
        need |= stmts[i].uses
        all_strings |= stmts[i].strings
        for key, _, v in stmts[i].table or []:
            if key in live.get(i, set()):
                need |= _names(v)
                all_strings |= _strings(v)

    # ---- the text: removed statements (with the comments right above them), table entries, imports
    drop_lines: set[int] = set()
    replace: dict[int, str] = {}  # first line (0-based) -> replacement text for that statement's lines
    edits: list[tuple[int, int, int, int]] = []  # removed spans inside kept tables: (l0, c0, l1, c1), 0-based
    imports: dict[str, set[str] | None] = {}
    for i, st in enumerate(stmts):
        if i not in keep:
            first = st.start - 1
            while first > 0 and lines[first - 1].strip().startswith("#"):
                first -= 1
            drop_lines.update(range(first, st.end))
            continue
        node = st.node
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            names = [a for a in node.names if (a.asname or a.name.split(".")[0]) in need | all_strings
                     or (a.asname or a.name.split(".")[0]) not in used_anywhere or st.root]  # fmt: skip
            for mod, name, alias in _local_module(node, hw, set(local)):
                if alias not in {a.asname or a.name.split(".")[0] for a in names}:
                    continue
                if name is None:
                    attrs = _attributes_of(alias, [stmts[j].node for j in keep])
                    imports[mod] = None if attrs is None or imports.get(mod, set()) is None else (
                        imports.get(mod, set()) | attrs)  # type: ignore[operator]
                elif imports.get(mod, set()) is not None:
                    imports.setdefault(mod, set()).add(name)  # type: ignore[union-attr]
            if len(names) < len(node.names):
                new = ast.ImportFrom(node.module, names, node.level) if isinstance(node, ast.ImportFrom) \
                    else ast.Import(names)  # fmt: skip
                replace[st.start - 1] = ast.unparse(new) + "\n"
                drop_lines.update(range(st.start, st.end))
        if st.table:
            entries = st.table
            for j, (key, knode, vnode) in enumerate(entries):
                if key in live.get(i, set()):
                    continue
                l0, c0 = knode.lineno - 1, knode.col_offset
                if j + 1 < len(entries):
                    nxt = entries[j + 1][1]
                    l1, c1 = nxt.lineno - 1, nxt.col_offset
                else:
                    l1, c1 = (vnode.end_lineno or vnode.lineno) - 1, vnode.end_col_offset or 0
                    rest = lines[l1][c1:]
                    if rest.lstrip().startswith(","):
                        c1 += len(rest) - len(rest.lstrip()) + 1
                edits.append((l0, c0, l1, c1))

    out = list(lines)
    for l0, c0, l1, c1 in sorted(edits, reverse=True):
        merged = out[l0][:c0] + out[l1][c1:]
        out[l0 : l1 + 1] = [merged] + [""] * (l1 - l0)
    text_lines = []
    for n, line in enumerate(out):
        if n in replace:
            text_lines.append(replace[n])
        elif n in drop_lines:
            continue
        elif line == "" and n < len(lines) and lines[n] != "":
            continue  # a line folded into an edit above
        elif line.strip() in ("", "# fmt: skip") and lines[n].strip() not in ("", "# fmt: skip"):
            continue  # a line that an edit emptied
        else:
            text_lines.append(line)
    result = re.sub(r"\n{4,}", "\n\n\n", "".join(text_lines)).rstrip("\n") + "\n"
    ast.parse(result)  # the pruned module is still Python
    body = [stmts[i] for i in keep]
    empty = all(isinstance(s.node, (ast.Import, ast.ImportFrom)) or (s.root and isinstance(s.node, ast.Expr))
                for s in body)  # fmt: skip
    kept_names = set().union(*(stmts[i].defines for i in keep)) if keep else set()
    return Pruned(result, kept_names, all_strings, imports, empty)


def _attributes_of(alias: str, nodes: list[ast.stmt]) -> set[str] | None:
    """Attributes read from the module bound to ``alias`` (None: the module is used as a whole)."""
    attrs: set[str] = set()
    bases: set[int] = set()
    for node in nodes:
        for n in ast.walk(node):
            if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and n.value.id == alias:
                attrs.add(n.attr)
                bases.add(id(n.value))
    for node in nodes:
        for n in ast.walk(node):
            if isinstance(n, ast.Name) and n.id == alias and id(n) not in bases and isinstance(n.ctx, ast.Load):
                return None
    return attrs


# ---- one assignment's graded tests -----------------------------------------------------------------
def _graded(hw: str, stem: str) -> dict[str, str]:
    """Graded test function name -> visibility, from the imported module."""
    mod = importlib.import_module(f"autograder.{hw}.{stem}")
    return {name: fn._graded.visibility for name, fn in vars(mod).items()
            if callable(fn) and hasattr(fn, "_graded") and getattr(fn, "__module__", "") == mod.__name__}  # fmt: skip


def visible_tests(hw: str) -> dict[str, str]:
    """The released graded tests of ``hw``: ``{relative path: pruned text}`` of ``autograder/HW/``
    (tests, probes, helpers and ``__init__.py``; data files the kept code names)."""
    folder = REPO / "autograder" / hw
    sources = {p.stem: p.read_text(encoding="utf-8") for p in sorted(folder.glob("*.py"))}
    # probes.py's ``__all__`` names every probe as a string: it must not keep the hidden tests' probes
    # alive, so it is set aside here and written back naming only the probes that are kept
    exported = _exports(sources["probes"]) if "probes" in sources else None
    if exported is not None:
        sources["probes"] = _without_exports(sources["probes"])
    helpers = {s for s in sources if s not in ("__init__", "probes") and not s.startswith("test_")}
    config = importlib.import_module(f"autograder.{hw}")
    child = {Path(rel).stem for rel in getattr(getattr(config, "SANDBOX", None), "child_files", ())}
    out: dict[str, str] = {"__init__.py": sources.get("__init__", "")}
    needs: dict[str, set[str] | None] = {}
    strings: set[str] = set()

    def merge(imports: dict[str, set[str] | None]) -> None:
        for mod, names in imports.items():
            if names is None or needs.get(mod, set()) is None:
                needs[mod] = None
            else:
                needs[mod] = needs.get(mod, set()) | names  # type: ignore[operator]

    for stem, text in sources.items():
        if not stem.startswith("test_"):
            continue
        vis = _graded(hw, stem)
        visible = {n for n, v in vis.items() if v == "visible"}
        if not visible:
            continue
        pr = prune(text, visible, set(vis) - visible, hw, helpers)
        out[f"{stem}.py"] = pr.text
        strings |= pr.strings
        merge(pr.imports)
    # helpers and probes, to a fixed point (a helper may import another, probes are named by strings)
    done: dict[str, Pruned] = {}
    for _ in range(len(sources) + 2):
        before = (json.dumps({k: sorted(v) if v is not None else None for k, v in needs.items()}), len(strings))
        for stem in sorted(helpers | {"probes"} & set(sources)):
            if stem == "probes":
                defs = {n.name for n in ast.parse(sources[stem]).body if isinstance(n, ast.FunctionDef)}
                roots = defs & strings
            else:
                want = needs.get(stem, set())
                roots = set(_top_names(sources[stem])) if want is None else set(want)
            if not roots and stem not in child:
                done.pop(stem, None)
                continue
            pr = prune(sources[stem], roots, set(), hw, helpers)
            done[stem] = pr
            strings |= pr.strings
            merge(pr.imports)
        after = (json.dumps({k: sorted(v) if v is not None else None for k, v in needs.items()}), len(strings))
        if after == before:
            break
    for stem, pr in done.items():
        if stem == "probes" and pr.empty:
            continue
        out[f"{stem}.py"] = pr.text
        if stem == "probes" and exported is not None:
            held = probeset.probe_names(pr.text) | {
                a.asname or a.name for n in ast.parse(pr.text).body if isinstance(n, ast.ImportFrom) for a in n.names}
            out["probes.py"] = pr.text.rstrip("\n") + f"\n\n__all__ = {[n for n in exported if n in held]!r}\n"
    for p in sorted(folder.iterdir()):  # data files only if the kept code names them
        if p.is_file() and p.suffix not in (".py", ".pyc") and any(p.name in t for t in out.values()):
            out[p.name] = p.read_bytes().decode("utf-8", "surrogateescape")
    return out


def _exports(text: str) -> list[str] | None:
    """The names of a module's top-level ``__all__`` list (None: it has none)."""
    for node in ast.parse(text).body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets):
            return [e.value for e in getattr(node.value, "elts", []) if isinstance(e, ast.Constant)]
    return None


def _without_exports(text: str) -> str:
    """``text`` without its top-level ``__all__`` assignment (its lines blanked, so line numbers hold)."""
    lines = text.splitlines(keepends=True)
    for node in ast.parse(text).body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets):
            for i in range(node.lineno - 1, node.end_lineno or node.lineno):
                lines[i] = "\n"
    return "".join(lines)


def _top_names(text: str) -> list[str]:
    names: list[str] = []
    for st in _statements(ast.parse(text)):
        names += sorted(st.defines)
    return names


def hidden_summary(hw: str) -> dict:
    """What ``check`` may say about the hidden tests: their points, and the student functions only they exercise."""
    from autograder.course.coverage import hidden_only  # noqa: PLC0415  (instructors' side only)

    points = 0.0
    for path in sorted((REPO / "autograder" / hw).glob("test_*.py")):
        mod = importlib.import_module(f"autograder.{hw}.{path.stem}")
        points += sum(fn._graded.points for fn in vars(mod).values()
                      if hasattr(fn, "_graded") and fn._graded.visibility != "visible")  # fmt: skip
    return {"points": points, "functions": hidden_only(hw)}


# ---- the release -------------------------------------------------------------------------------------
def released_assignments(hws: list[str] | None = None) -> list[str]:
    """The assignments that can be released (a reference and graded tests); ``hws`` checked against them,
    with every assignment they require (``REQUIRES``: their code imports its handout) added."""
    from autograder.grader.plugin import assignments, requires  # noqa: PLC0415

    known = [hw for hw in assignments() if (REPO / "solutions" / hw).is_dir()]
    if not hws:
        return known
    unknown = [hw for hw in hws if hw not in known]
    if unknown:
        raise ReleaseError(f"unknown assignment {unknown[0]!r}; choose from: {', '.join(known)}")
    todo, chosen = list(hws), set()
    while todo:
        hw = todo.pop()
        if hw in chosen:
            continue
        chosen.add(hw)
        for dep in requires(hw):
            if dep not in known:
                raise ReleaseError(f"{hw} requires {dep} (its code imports that handout), which cannot be released")
            todo.append(dep)
    return [hw for hw in known if hw in chosen]


def lecture_of(name: str, hws: list[str]) -> str | None:
    """The assignment a lecture file belongs to: ``NN_topic.md`` goes with ``hwN_*``."""
    m = LECTURE.match(name)
    if not m:
        return None
    return next((hw for hw in hws if re.fullmatch(rf"hw0*{int(m.group('num'))}_\w+", hw)), None)


def _title(readme: str, hw: str) -> str:
    """The handout's title without its "hw1 —" or "Homework 5:" prefix."""
    first = next((ln for ln in readme.splitlines() if ln.startswith("# ")), f"# {hw}")
    title = re.sub(r"^(hw\d+|homework\s+\d+)\s*[—:-]\s*", "", first[2:].strip(), flags=re.I) or hw
    return title[:1].upper() + title[1:]


def _write(path: Path, data: str | bytes, mode: int = 0o644) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data.encode("utf-8") if isinstance(data, str) else data)
    path.chmod(mode)


def build(out: Path, hws: list[str] | None = None) -> dict:
    """Write the release of ``hws`` (default: every assignment) to ``out``; returns a summary
    (``hws``, ``files``, ``bytes``). ``out`` must not exist or be empty; it is written in a temp
    folder beside it and moved into place, so a failed build leaves nothing."""
    hws = released_assignments(hws)
    out = Path(out).resolve()
    if out == REPO or out in REPO.parents or (REPO in out.parents and out.relative_to(REPO).parts[0] != "build"):
        raise ReleaseError(f"{out}: write the release outside this repository, or under build/")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ReleaseError(f"{out} exists and is not empty (remove it, or choose another folder)")
    for hw in hws:
        rep = handouts.compare(REPO / "solutions" / hw, REPO / "assignments" / hw)
        if not rep.ok:
            raise ReleaseError(f"assignments/{hw} is stale ({rep.lines()[0].split()[-1]}); run `make handouts` first")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}-", dir=out.parent))
    try:
        _build_into(tmp, hws)
        if out.exists():
            out.rmdir()
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    files = [p for p in out.rglob("*") if p.is_file()]
    return {"hws": hws, "files": len(files), "bytes": sum(p.stat().st_size for p in files), "out": str(out)}


def _build_into(root: Path, hws: list[str]) -> None:
    root.chmod(0o755)
    # the handouts, generated from the reference
    _write(root / "assignments" / "__init__.py", (REPO / "assignments" / "__init__.py").read_bytes())
    readmes = {}
    for hw in hws:
        for rel, data in handouts.generate(REPO / "solutions" / hw).items():
            _write(root / "assignments" / hw / rel, data)
        readmes[hw] = handouts.generate(REPO / "solutions" / hw).get("README.md", b"").decode("utf-8")
    # the shared library
    shutil.copytree(REPO / "rlcourse", root / "rlcourse", ignore=SKIP)
    # the grader check needs, and the visible tests
    tests: list[str] = []
    for hw in hws:
        for rel, text in visible_tests(hw).items():
            _write(root / "autograder" / hw / rel, text)
            tests.append(text)
        _write(root / "autograder" / hw / "hidden.json", json.dumps(hidden_summary(hw), indent=1) + "\n")
    for rel in grader_modules():
        _write(root / "autograder" / rel, (REPO / "autograder" / rel).read_bytes())
    _write(root / "autograder" / "pytest.ini", (REPO / "autograder" / "pytest.ini").read_bytes())
    # lectures of the released assignments, without worked answers, and the figures they show
    lectures = {}
    for p in sorted((REPO / "lectures").glob("*.md")):
        hw = lecture_of(p.name, hws)
        if hw is None:
            continue
        text = handouts.transform_markdown(p.read_text(encoding="utf-8"), f"lectures/{p.name}")
        if text is None:
            continue
        _write(root / "lectures" / p.name, text)
        lectures[hw] = p.name
        for m in LINK.finditer(text):
            rel = m.group("path").split("#")[0]
            src = (REPO / "lectures" / rel).resolve()
            if rel and not rel.startswith(("http:", "https:")) and (REPO / "lectures") in src.parents \
                    and src.is_file() and src.suffix != ".md":  # fmt: skip
                _write(root / "lectures" / src.relative_to(REPO / "lectures"), src.read_bytes())
    # the repository around them
    _write(root / "requirements.txt", (REPO / "requirements.txt").read_bytes())
    _write(root / "pyproject.toml", _pyproject())
    for src in sorted(p for p in TEMPLATES.rglob("*") if p.is_file() and "__pycache__" not in p.parts):
        rel = src.relative_to(TEMPLATES)
        _write(root / rel, src.read_bytes(), 0o755 if src.stat().st_mode & 0o111 else 0o644)
    _write(root / "README.md", student_readme(hws, readmes, lectures))


def grader_modules() -> list[str]:
    """The grader files the release ships (relative to ``autograder/``): the top-level modules and
    every module of the grader's and the child's folders; never ``autograder/course/``."""
    top = [p.name for p in sorted((REPO / "autograder").glob("*.py"))]
    roles = [p.relative_to(REPO / "autograder").as_posix() for role in RELEASED_ROLES
             for p in sorted((REPO / "autograder" / role).glob("*.py"))]  # fmt: skip
    return top + roles


def _pyproject() -> str:
    """The project file without the settings of instructor-only folders."""
    kept, skip = [], False
    for line in (REPO / "pyproject.toml").read_text().splitlines():
        if line.startswith("[tool.ruff.lint.per-file-ignores]"):
            skip = True
            continue
        if skip and line.startswith("["):
            skip = False
        if not skip:
            kept.append(line)
    return re.sub(r"\n{3,}", "\n\n", "\n".join(kept)).strip() + "\n"


def student_readme(hws: list[str], readmes: dict[str, str], lectures: dict[str, str]) -> str:
    rows = "\n".join(
        f"| [`{hw}`](assignments/{hw}/README.md) | {_title(readmes.get(hw, ''), hw)} | "
        + (f"[notes](lectures/{lectures[hw]})" if hw in lectures else "") + " |"
        for hw in hws
    )
    first = hws[0] if hws else "hw1_info_theory"
    return (TEMPLATES / "README.md").read_text(encoding="utf-8").format(rows=rows, hw=first)
