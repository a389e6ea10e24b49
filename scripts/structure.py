#!/usr/bin/env python3
"""The repository's structure, from the source alone (Python 3, no packages):

- import cycles between the source files of each crate (`use crate::…`, `use super::…`,
  `crate::a::b` paths and child modules named in a file), found as strongly connected
  components of the file graph; test modules (`tests.rs`, `#[cfg(test)] mod tests`) left out;
- source files over the size limit, tests and generated code left out;
- functions over the length limit.

    python3 scripts/structure.py [--max-file 700] [--max-fn 80] [--top 15]

Exits 1 when there is a cycle, so CI can hold the line; prints what it found either way.
"""

import argparse
import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
IDENT = r"[A-Za-z_][A-Za-z0-9_]*"
GENERATED = ("generated", "_generated")


def crates():
    """Every crate source root: `src/` beside a Cargo.toml, outside target/."""
    for toml in sorted(ROOT.rglob("Cargo.toml")):
        if "target" in toml.parts or ".git" in toml.parts:
            continue
        src = toml.parent / "src"
        if src.is_dir():
            yield src


def module_of(src, path):
    rel = path.relative_to(src).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] in ("mod", "lib", "main"):
        parts.pop()
    return tuple(parts)


def strip_tests(text):
    """The file without its test module and comments."""
    cut = re.search(r"^#\[cfg\(test\)\]\s*\nmod tests\b", text, re.M)
    if cut:
        text = text[: cut.start()]
    text = re.sub(r"//[^\n]*", "", text)
    return text


def use_paths(text):
    """Every path a `use` statement names, braces expanded."""
    out = []
    for m in re.finditer(r"\buse\s+([^;]+);", text):
        out.extend(expand(re.sub(r"\s+", "", m.group(1))))
    return out


def expand(tree):
    i = tree.find("{")
    if i < 0:
        return [tree.split(" as ")[0]]
    head, body = tree[:i], tree[i + 1 : tree.rindex("}")]
    items, depth, cur = [], 0, ""
    for ch in body:
        if ch == "," and depth == 0:
            items.append(cur)
            cur = ""
            continue
        depth += ch == "{"
        depth -= ch == "}"
        cur += ch
    items.append(cur)
    out = []
    for item in filter(None, items):
        out.extend(expand(head + item) if item != "self" else [head.rstrip(":")])
    return out


def resolve(path, here, modules, children, reexports=None):
    """The module a path points into (the longest module prefix, through the re-exports
    of that module: `crate::Name` with `pub use law::Name` in lib.rs is law.rs), or None."""
    segs = [s for s in path.split("::") if s]
    if not segs:
        return None
    base = None
    if segs[0] == "crate":
        base, segs = (), segs[1:]
    elif segs[0] in ("super", "self"):
        base = here
        while segs and segs[0] in ("super", "self"):
            base = base[:-1] if segs[0] == "super" else base
            segs = segs[1:]
    elif here + (segs[0],) in modules and segs[0] in children.get(here, ()):
        base = here
    else:
        return None
    best, used = None, 0
    for n in range(len(segs) + 1):
        cand = base + tuple(segs[:n])
        if cand in modules:
            best, used = cand, n
    if reexports is not None and best is not None and used < len(segs):
        target = reexports.get(best, {}).get(segs[used])
        if target is not None:
            return target
    return best


def graph(src):
    files = {}
    for path in sorted(src.rglob("*.rs")):
        if path.name == "tests.rs" or "tests" in path.relative_to(src).parts[:-1]:
            continue
        files[module_of(src, path)] = path
    modules = set(files)
    children = {}
    for m in modules:
        if m:
            children.setdefault(m[:-1], set()).add(m[-1])
    texts = {m: strip_tests(path.read_text()) for m, path in files.items()}
    # `pub use a::Name;` in module m: Name, named through m, lives in a.
    reexports = {}
    for m, text in texts.items():
        for st in re.finditer(r"\bpub(?:\([^)]*\))?\s+use\s+([^;]+);", text):
            for p in expand(re.sub(r"\s+", "", st.group(1))):
                name = p.split("::")[-1]
                target = resolve(p, m, modules, children)
                if target is not None and target != m:
                    reexports.setdefault(m, {})[name] = target
    edges = {m: set() for m in modules}
    for m, text in texts.items():
        paths = use_paths(text)
        paths += re.findall(rf"\b(?:crate|super|self)(?:::{IDENT})+", text)
        for p in paths:
            t = resolve(p, m, modules, children, reexports)
            if t is not None and t != m:
                edges[m].add(t)
    return files, edges


def sccs(edges):
    """Tarjan's strongly connected components."""
    index, low, stack, on, out, n = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = n[0]
        n[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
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
            out.append(comp)

    sys.setrecursionlimit(10000)
    for v in sorted(edges):
        if v not in index:
            visit(v)
    return [c for c in out if len(c) > 1]


def functions(path):
    """`(lines, name)` of every function of a rustfmt'd file, test modules left out."""
    lines = path.read_text().split("\n")
    out = []
    in_tests = False
    for i, line in enumerate(lines):
        if re.match(r"^#\[cfg\(test\)\]", line) and i + 1 < len(lines):
            in_tests = in_tests or lines[i + 1].startswith("mod tests")
        if in_tests:
            break
        m = re.match(rf"^(\s*)(?:pub(?:\([^)]*\))?\s+)?(?:const\s+)?(?:unsafe\s+)?fn\s+({IDENT})", line)
        if not m or line.rstrip().endswith(";"):
            continue
        close = m.group(1) + "}"
        for j in range(i + 1, len(lines)):
            if lines[j] == close:
                out.append((j - i + 1, m.group(2)))
                break
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--max-file", type=int, default=700)
    ap.add_argument("--max-fn", type=int, default=80)
    ap.add_argument("--top", type=int, default=15)
    ap.add_argument("--edges", action="store_true", help="print the imports inside each cycle")
    a = ap.parse_args()
    cycles = 0
    long_files, long_fns = [], []
    for src in crates():
        files, edges = graph(src)
        crate = src.parent.relative_to(ROOT)
        for comp in sccs(edges):
            cycles += 1
            names = sorted(str(files[m].relative_to(ROOT)) for m in comp)
            print(f"cycle in {crate}: " + " ↔ ".join(names))
            if a.edges:
                for m in sorted(comp):
                    for t in sorted(edges[m] & set(comp)):
                        print(f"    {files[m].relative_to(src)} → {files[t].relative_to(src)}")
        for path in sorted(src.rglob("*.rs")):
            if path.name == "tests.rs" or any(g in path.name for g in GENERATED):
                continue
            rel = str(path.relative_to(ROOT))
            n = len(path.read_text().split("\n")) - 1
            if n > a.max_file:
                long_files.append((n, rel))
            for length, name in functions(path):
                if length > a.max_fn:
                    long_fns.append((length, f"{rel}: {name}"))
    print(f"{cycles} import cycles between files")
    print(f"{len(long_files)} source files over {a.max_file} lines (tests left out)")
    for n, rel in sorted(long_files, reverse=True):
        print(f"  {n:5}  {rel}")
    print(f"{len(long_fns)} functions over {a.max_fn} lines; the longest:")
    for n, name in sorted(long_fns, reverse=True)[: a.top]:
        print(f"  {n:5}  {name}")
    return 1 if cycles else 0


if __name__ == "__main__":
    sys.exit(main())
