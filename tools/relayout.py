"""Move jamcli modules to a new layout and rewrite every import that names them (issue 22).

usage: python tools/relayout.py ROOT MAPPING.json [--dry]

``tools/layout-physics.json`` is the planned physics sub-package layout (interactions,
packing, harmonic, dynamics, analysis) and figures/. Tried on a clone of 0.2.0: every module
imports, and ``ruff check --fix --select I`` then sorts the rewritten imports; a few docstring
lines that name moved modules grow past 100 characters and need rewrapping by hand. Apply it
on a quiet tree (no branch open on the moved files), then compare stores bit for bit.

MAPPING: {"jamcli.physics.nve": "jamcli.physics.dynamics.nve", ...} (modules, not packages).
Files under ROOT/jamcli get relative imports (from their new location); files elsewhere
(tests, benchmarks, examples) get absolute ones. Dotted strings naming a moved module (e.g.
monkeypatch targets, "-m jamcli.cli") are rewritten too. git mv does the moves.
"""

import ast
import json
import re
import subprocess
import sys
from pathlib import Path


def modname(root, path):
    rel = path.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def is_pkg(path):
    return path.name == "__init__.py"


def resolve(cur_mod, cur_is_pkg, level, module):
    if level == 0:
        return module
    base = cur_mod.split(".")
    if not cur_is_pkg:
        base = base[:-1]
    if level > 1:
        base = base[: len(base) - (level - 1)]
    return ".".join(base + ([module] if module else []))


def relative(from_mod, from_is_pkg, target):
    """Relative module spec (level dots + rest) of ``target`` seen from module ``from_mod``."""
    here = from_mod.split(".") if from_is_pkg else from_mod.split(".")[:-1]
    tgt = target.split(".")
    common = 0
    while common < min(len(here), len(tgt)) and here[common] == tgt[common]:
        common += 1
    if common == 0:
        return target
    level = len(here) - common + 1
    return "." * level + ".".join(tgt[common:])


def rewrite_file(path, root, mapping, new_mod, new_is_pkg, in_pkg):
    src = path.read_text()
    # dotted strings and attribute paths naming moved modules (longest first)
    short = {
        o.removeprefix("jamcli."): n.removeprefix("jamcli.")
        for o, n in mapping.items()
        if o.count(".") >= 2
    }
    # (before the import pass, which then sees the new names: running it after would rename
    # the rewritten imports again, jamcli.store.check → jamcli.store.io.check)
    # one pass per table, so a rewritten name is never rewritten again (jamcli.storecheck →
    # jamcli.store.check must not then match jamcli.store)
    for table in (mapping, short):
        alts = "|".join(re.escape(o) for o in sorted(table, key=len, reverse=True))
        src = re.sub(rf"(?<![\w.])(?:{alts})(?![\w])", lambda m, t=table: t[m.group(0)], src)
    tree = ast.parse(src)
    cur_old = modname(root, path) if in_pkg else None
    lines = src.splitlines(keepends=True)
    offs = [0]
    for ln in lines:
        offs.append(offs[-1] + len(ln))
    edits = []

    def spec(target):
        if in_pkg:
            return relative(new_mod, new_is_pkg, target)
        return target

    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            absmod = (
                resolve(cur_old, is_pkg(path), node.level, node.module)
                if in_pkg or node.level == 0
                else None
            )
            if absmod is None:
                continue
            groups = {}  # target module -> list of alias texts
            order = []
            changed = False
            for a in node.names:
                full = f"{absmod}.{a.name}"
                if full in mapping:  # a module imported by name from its package
                    tpkg, _, tname = mapping[full].rpartition(".")
                    txt = (
                        tname
                        if a.asname is None and tname == a.name
                        else f"{tname} as {a.asname or a.name}"
                    )
                    key = tpkg
                    changed = True
                else:
                    key = mapping.get(absmod, absmod)
                    if key != absmod:
                        changed = True
                    txt = a.name if a.asname is None else f"{a.name} as {a.asname}"
                if key not in groups:
                    groups[key] = []
                    order.append(key)
                groups[key].append(txt)
            if not changed and in_pkg and node.level > 0:
                # the importing module itself moved: its relative imports must follow
                want = spec(absmod)
                cur = "." * node.level + (node.module or "")
                if want == cur:
                    continue
                changed = True
            elif not changed:
                continue
            start = offs[node.lineno - 1] + node.col_offset
            end = offs[node.end_lineno - 1] + node.end_col_offset
            if len(order) == 1 and all(f"{absmod}.{a.name}" not in mapping for a in node.names):
                # names from one module: rewrite only the module spec (comments, layout kept)
                head = re.match(r"from\s+\.*[\w.]*\s+import", src[start:end])
                edits.append((start, start + head.end(), f"from {spec(order[0])} import"))
                continue
            indent = " " * node.col_offset
            stmts = []
            for key in order:
                names = ", ".join(groups[key])
                line = f"from {spec(key)} import {names}"
                if len(indent) + len(line) > 100:
                    body = ",\n".join(f"{indent}    {n}" for n in groups[key])
                    line = f"from {spec(key)} import (\n{body},\n{indent})"
                stmts.append(line)
            edits.append((start, end, ("\n" + indent).join(stmts)))
        elif isinstance(node, ast.Import):
            parts = []
            changed = False
            for a in node.names:
                tgt = mapping.get(a.name, a.name)
                changed |= tgt != a.name
                parts.append(tgt if a.asname is None else f"{tgt} as {a.asname}")
            if changed:
                start = offs[node.lineno - 1] + node.col_offset
                end = offs[node.end_lineno - 1] + node.end_col_offset
                edits.append((start, end, "import " + ", ".join(parts)))
    for start, end, txt in sorted(edits, reverse=True):
        src = src[:start] + txt + src[end:]
    return src


def main():
    root = Path(sys.argv[1]).resolve()
    mapping = json.loads(Path(sys.argv[2]).read_text())
    dry = "--dry" in sys.argv
    files = [
        p
        for d in ("jamcli", "tests", "benchmarks", "examples")
        for p in (root / d).rglob("*.py")
        if ".venv" not in p.parts
    ]
    new_src = {}
    for p in files:
        in_pkg = p.is_relative_to(root / "jamcli")
        old = modname(root, p) if in_pkg else None
        new = mapping.get(old, old)
        new_src[p] = rewrite_file(p, root, mapping, new, is_pkg(p), in_pkg)
    for p, s in new_src.items():
        if s != p.read_text():
            print("rewrite", p.relative_to(root))
            if not dry:
                p.write_text(s)
    # create packages and move
    for old, new in mapping.items():
        src = root / (old.replace(".", "/") + ".py")
        dst = root / (new.replace(".", "/") + ".py")
        print("move", src.relative_to(root), "->", dst.relative_to(root))
        if dry:
            continue
        dst.parent.mkdir(parents=True, exist_ok=True)
        d = dst.parent
        while d != root / "jamcli" and not (d / "__init__.py").exists():
            (d / "__init__.py").write_text("")
            subprocess.run(["git", "add", str(d / "__init__.py")], cwd=root, check=True)
            d = d.parent
        subprocess.run(["git", "mv", str(src), str(dst)], cwd=root, check=True)


if __name__ == "__main__":
    main()
