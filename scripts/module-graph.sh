#!/usr/bin/env bash
# Print the workspace's crate graph and the `dfac` library's module graph, as Mermaid, and
# exit 1 if either has a cycle.
#
#   scripts/module-graph.sh            # both graphs (Markdown with two mermaid blocks)
#
# Crate graph: path dependencies between workspace members, from
# `cargo metadata --format-version 1 --no-deps --offline` (no build). Normal and build
# dependencies only: dev-dependencies (tests, benches) may point back up and are not part of
# the layering.
#
# Module graph: for each top-level module of dfac/src (a file `x.rs` or a folder `x/`), the
# other top-level modules its code names as `crate::<other>` (also inside `use crate::{..}`
# groups) or, from a top-level file, as `super::<other>`. Comments and `#[cfg(test)]` code
# (inline test modules, `tests.rs` files) are left out: test code may use any module.
#
# Needs cargo and python3. Run from anywhere inside the repository.
set -euo pipefail

root=$(git -C "$(dirname "$0")" rev-parse --show-toplevel)
cd "$root"

meta=$(mktemp)
trap 'rm -f "$meta"' EXIT
cargo metadata --format-version 1 --no-deps --offline >"$meta"

python3 - "$root" "$meta" <<'PY'
import json, os, re, sys

root = sys.argv[1]
with open(sys.argv[2], encoding="utf-8") as f:
    meta = json.load(f)


def cycle(nodes, edges):
    """A cycle as a list of nodes, or None (depth-first search)."""
    state, stack = {}, []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in sorted(edges.get(n, ())):
            if state.get(m) == 1:
                return stack[stack.index(m):] + [m]
            if m not in state:
                c = visit(m)
                if c:
                    return c
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(nodes):
        if n not in state:
            c = visit(n)
            if c:
                return c
    return None


def mermaid(title, nodes, edges):
    print(f"{title}\n\n```mermaid\ngraph TD")
    # A node without edges of its own is drawn as a target; alone only if nothing points to it.
    targets = {m for ms in edges.values() for m in ms}
    for n in sorted(nodes):
        deps = " & ".join(node(m) for m in sorted(edges.get(n, ())))
        if deps:
            print(f"    {node(n)} --> {deps}")
        elif n not in targets:
            print(f"    {node(n)}")
    print("```\n")


def ident(n):
    return re.sub(r"[^A-Za-z0-9_]", "_", n)


def node(n):
    """A Mermaid node: its id, with the name as label when the name is not a valid id."""
    return n if ident(n) == n else f"{ident(n)}[{n}]"


# --- crates -------------------------------------------------------------------------------
members = set(meta["workspace_members"])
pkgs = [p for p in meta["packages"] if p["id"] in members]
names = {p["name"] for p in pkgs}
crates = {}
for p in pkgs:
    crates[p["name"]] = {
        d["name"]
        for d in p["dependencies"]
        if d.get("path") and d["name"] in names and d.get("kind") in (None, "build")
    }

# --- modules of dfac/src -------------------------------------------------------------------
src = os.path.join(root, "dfac", "src")
mods = {}
for e in sorted(os.listdir(src)):
    path = os.path.join(src, e)
    if e.endswith(".rs") and e not in ("lib.rs", "main.rs"):
        mods[e[:-3]] = [(path, True)]
    elif os.path.isdir(path):
        files = []
        for d, _, fs in os.walk(path):
            for f in fs:
                if f.endswith(".rs") and f != "tests.rs":
                    # mod.rs sits at the module's level: its `super::` is the crate root.
                    top = f == "mod.rs" and d == path
                    files.append((os.path.join(d, f), top))
        mods[e] = sorted(files)


def strip(text):
    """Drop comments and #[cfg(test)] items (brace-matched) from Rust source."""
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    text = re.sub(r"//[^\n]*", "", text)
    out, i = [], 0
    for m in re.finditer(r"#\[cfg\(test\)\]", text):
        if m.start() < i:
            continue
        out.append(text[i:m.start()])
        j = m.end()
        semi, brace = text.find(";", j), text.find("{", j)
        if brace == -1 or (semi != -1 and semi < brace):
            i = semi + 1  # `mod tests;` or one item: its file is skipped above
            continue
        depth, k = 0, brace
        while k < len(text):
            if text[k] == "{":
                depth += 1
            elif text[k] == "}":
                depth -= 1
                if depth == 0:
                    break
            k += 1
        i = k + 1
    out.append(text[i:])
    return "".join(out)


def group_heads(body):
    """Top-level names of a `{a::b, c, d::{e, f}}` group."""
    heads, depth, cur = [], 0, ""
    for ch in body:
        if ch == "{":
            depth += 1
        elif ch == "}":
            depth -= 1
        if depth == 0 and ch == ",":
            heads.append(cur)
            cur = ""
        elif depth == 0 or ch not in "{}":
            cur += ch if depth == 0 else ""
    heads.append(cur)
    return {re.match(r"\s*([A-Za-z_][A-Za-z0-9_]*)", h).group(1) for h in heads if h.strip()}


def refs(text, top):
    found = set()
    prefixes = [r"crate::"] + ([r"\bsuper::"] if top else [])
    for p in prefixes:
        for m in re.finditer(p + r"\s*(\{|[A-Za-z_][A-Za-z0-9_]*)", text):
            if m.group(1) == "{":
                depth, k = 1, m.end()
                while k < len(text) and depth:
                    depth += {"{": 1, "}": -1}.get(text[k], 0)
                    k += 1
                found |= group_heads(text[m.end():k - 1])
            else:
                found.add(m.group(1))
    return found


modules = {}
for name, files in mods.items():
    deps = set()
    for path, top in files:
        with open(path, encoding="utf-8") as f:
            deps |= refs(strip(f.read()), top)
    modules[name] = {d for d in deps if d in mods and d != name}

mermaid("Crates (path dependencies between workspace members; dev-dependencies left out):",
        crates.keys(), crates)
mermaid("Modules of the `dfac` library (dfac/src; which top-level module refers to which):",
        modules.keys(), modules)

bad = 0
for what, nodes, edges in (("crate", crates.keys(), crates), ("module", modules.keys(), modules)):
    c = cycle(nodes, edges)
    if c:
        print(f"CYCLE in the {what} graph: {' -> '.join(c)}", file=sys.stderr)
        bad = 1
    else:
        print(f"no cycle in the {what} graph ({len(list(nodes))} nodes)", file=sys.stderr)
sys.exit(bad)
PY
