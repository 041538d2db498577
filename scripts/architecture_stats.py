"""Figures of dexvil's structure: the CLI module's size, the longest functions, and import cycles between its modules.

    python scripts/architecture_stats.py [SRC]   (default: src/dexvil)

Every import counts, a lazy one inside a function too, since it ties the modules together all the same.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(tree: ast.AST, modules: set[str]) -> set[str]:
    """The dexvil modules a module imports (`from dexvil.x import y` counts dexvil.x.y when that is a module)."""
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names if alias.name in modules}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                found.add(sub if sub in modules else node.module)
    return found & modules


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        for other in graph[node]:
            if other not in index:
                visit(other)
                low[node] = min(low[node], low[other])
            elif other in stack:
                low[node] = min(low[node], index[other])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in graph:
        if node not in index:
            visit(node)
    return found


def main() -> None:
    root = Path(sys.argv[1] if len(sys.argv) > 1 else "src/dexvil")
    files = sorted(root.rglob("*.py"))
    trees = {module_name(path, root): ast.parse(path.read_text()) for path in files}
    modules = set(trees)
    # A package imports its submodules' names through `from dexvil.pkg import x`; don't count pkg -> pkg.x edges
    # that only exist because of that form as cycles with the package itself.
    graph = {name: {other for other in imports(tree, modules) if other != name} for name, tree in trees.items()}
    functions = []
    for name, tree in trees.items():
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                functions.append((node.end_lineno - node.lineno + 1, f"{name}.{node.name}"))
    functions.sort(reverse=True)
    cli = next((path for path in (root / "cli" / "commands.py", root / "cli.py") if path.exists()), None)
    print(f"modules: {len(files)}, lines: {sum(len(p.read_text().splitlines()) for p in files)}")
    print(f"cli lines ({cli.relative_to(root) if cli else 'none'}): {len(cli.read_text().splitlines()) if cli else 0}")
    print("longest functions: " + ", ".join(f"{qual} {lines}" for lines, qual in functions[:5]))
    found = cycles(graph)
    print(f"import cycles: {len(found)}" + "".join(f"\n  {' <-> '.join(c)}" for c in found))


if __name__ == "__main__":
    main()
