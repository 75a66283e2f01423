#!/usr/bin/env python3
"""Import circles between the files of each crate: no file may use a name from a file that,
directly or around a loop, uses one of its own.

    python3 scripts/import_cycles.py [SRC_DIR ...]    # default: src and crates/*/src
    python3 scripts/import_cycles.py --self-test      # the check finds a circle it is given

A file uses another when it names one of its items: through `use` (at any depth), or through
an inline path `crate::...`, `super::...` or `self::...` (and, in a module's own file, a path
into one of its child modules). A name re-exported (`pub use`) is followed to the file that
defines it, so a module that gathers its children's names for its users is not a use of them.
Comments, string literals and everything from a file's `#[cfg(test)]` on (its unit tests) are
left out. Paths written by macros (`$crate::...`) are not seen.

Exit status 0 when no crate has a circle; else 1, each circle printed with its edges.
"""

from __future__ import annotations

import os
import re
import sys
import tempfile
from typing import Dict, List, Set, Tuple

Module = Tuple[str, ...]


def crate_files(src: str) -> Dict[Module, str]:
    """The crate's module path of each source file under `src` (binaries under `bin/` left out)."""
    files: Dict[Module, str] = {}
    for dirpath, _, names in os.walk(src):
        for f in names:
            if not f.endswith(".rs"):
                continue
            path = os.path.join(dirpath, f)
            rel = os.path.relpath(path, src)[:-3].split(os.sep)
            if rel[0] == "bin":
                continue
            if rel[-1] == "mod":
                rel = rel[:-1]
            if rel in (["lib"], ["main"]):
                rel = []
            files[tuple(rel)] = path
    return files


def code_of(text: str) -> str:
    """The source without comments, string literals and its unit tests."""
    text = re.sub(r"//[^\n]*", "", text)
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    text = re.sub(r'"(\\.|[^"\\])*"', '""', text)
    cut = text.find("#[cfg(test)]")
    return text if cut < 0 else text[:cut]


def expand(tree: str) -> List[str]:
    """The paths of a `use` tree: `a::{b, c::{d, e}}` is `a::b`, `a::c::d`, `a::c::e`."""
    tree = tree.strip()
    brace = tree.find("{")
    if brace < 0:
        return [tree]
    prefix = tree[:brace].rstrip(":").rstrip()
    inner = tree[brace + 1 : tree.rfind("}")]
    items, depth, cur = [], 0, ""
    for ch in inner:
        depth += (ch == "{") - (ch == "}")
        if ch == "," and depth == 0:
            items.append(cur)
            cur = ""
        else:
            cur += ch
    items.append(cur)
    out = []
    for item in filter(None, (i.strip() for i in items)):
        for p in expand(item):
            out.append(prefix if p == "self" else f"{prefix}::{p}" if prefix else p)
    return out


def absolute(module: Module, parts: List[str]) -> Module:
    """`parts` (a path written in `module`'s file) from the crate root."""
    if parts and parts[0] == "crate":
        base: List[str] = []
        parts = parts[1:]
    else:
        base = list(module)
        if parts and parts[0] == "self":
            parts = parts[1:]
    while parts and parts[0] == "super":
        base = base[:-1]
        parts = parts[1:]
    return tuple(base + [p for p in parts if p not in ("self", "*")])


USE = re.compile(r"(?<![\w)])(pub(?:\([^)]*\))?\s+)?use\s+([^;]+);")
INLINE = re.compile(r"(?<![\w$:])((?:crate|super|self)(?:::[A-Za-z_][A-Za-z0-9_]*)+)")


def edges_of(src: str) -> Dict[Module, Set[Module]]:
    """Which files each file of the crate at `src` uses."""
    files = crate_files(src)
    code = {m: code_of(open(p, encoding="utf-8").read()) for m, p in files.items()}
    reexports: Dict[Module, Dict[str, Module]] = {}
    for m, text in code.items():
        for g in USE.finditer(text):
            if not g.group(1):
                continue
            for path in expand(g.group(2).replace("\n", " ")):
                parts = [p.strip() for p in path.split("::")]
                last = parts[-1].split(" as ")
                reexports.setdefault(m, {})[last[-1].strip()] = absolute(m, parts[:-1]) + (last[0].strip(),)

    def file_of(path: Module) -> Module:
        for _ in range(16):  # a chain of re-exports is short; a loop of them ends here
            k = max(k for k in range(len(path) + 1) if path[:k] in files)
            owner, rest = path[:k], path[k:]
            target = reexports.get(owner, {}).get(rest[0]) if rest else None
            if target is None or target == path:
                return owner
            path = target + rest[1:]
        return owner

    edges: Dict[Module, Set[Module]] = {m: set() for m in files}
    for m, text in code.items():
        paths = []
        for g in USE.finditer(text):
            if not g.group(1):
                paths += expand(g.group(2).replace("\n", " "))
        paths += [g.group(1) for g in INLINE.finditer(text)]
        for path in paths:
            parts = [p.split(" as ")[0].strip() for p in path.split("::")]
            if parts[0] not in ("crate", "super", "self"):
                if m + (parts[0],) not in files:
                    continue  # another crate, or a name in scope
                parts = ["self"] + parts
            used = file_of(absolute(m, parts))
            if used != m:
                edges[m].add(used)
    return edges


def circles(edges: Dict[Module, Set[Module]]) -> List[List[Module]]:
    """The strongly connected components of more than one file (Tarjan)."""
    index: Dict[Module, int] = {}
    low: Dict[Module, int] = {}
    stack: List[Module] = []
    on: Set[Module] = set()
    found: List[List[Module]] = []
    sys.setrecursionlimit(100_000)

    def visit(v: Module) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def name(m: Module) -> str:
    return "/".join(m) or "lib"


def check(srcs: List[str]) -> int:
    """Print every circle of the crates at `srcs`; the number found."""
    total = 0
    for src in srcs:
        edges = edges_of(src)
        for comp in circles(edges):
            total += 1
            print(f"{src}: import circle {' <-> '.join(map(name, comp))}")
            for a in comp:
                for b in sorted(edges[a] & set(comp)):
                    print(f"    {name(a)} uses {name(b)}")
    return total


def self_test() -> None:
    """The check finds a circle through a re-export and a `super` path, and none once it is cut."""
    with tempfile.TemporaryDirectory() as d:
        src = os.path.join(d, "src")
        os.makedirs(os.path.join(src, "a"))

        def write(path: str, text: str) -> None:
            with open(os.path.join(src, path), "w", encoding="utf-8") as f:
                f.write(text)

        write("lib.rs", "pub mod a;\npub mod b;\npub use a::leaf::Leaf;\n")
        write("a/mod.rs", "pub mod leaf;\npub use leaf::Leaf;\n")
        write("a/leaf.rs", "// use crate::b::B; (a comment)\npub struct Leaf;\nfn f() -> crate::b::B { crate::b::B }\n")
        write("b.rs", "use crate::Leaf;\npub struct B;\n#[cfg(test)]\nmod tests { use crate::a::leaf::Leaf; }\n")
        found = circles(edges_of(src))
        assert found == [[("a", "leaf"), ("b",)]], found
        write("a/leaf.rs", "pub struct Leaf;\n")
        assert circles(edges_of(src)) == [], "a cut circle is still reported"
    print("self-test: passed")


def main(argv: List[str]) -> int:
    if argv == ["--self-test"]:
        self_test()
        return 0
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
    srcs = argv or [os.path.join(root, "src")] + sorted(
        os.path.join(root, "crates", c, "src") for c in os.listdir(os.path.join(root, "crates"))
    )
    n = check([s for s in srcs if os.path.isdir(s)])
    print(f"import circles: {n} in {len(srcs)} crates")
    return 1 if n else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
