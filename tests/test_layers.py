"""The package's layers: no import circle anywhere in ``src/aacas`` (grimp's import graph).

The layer order itself is the ``lint-imports`` contract in ``pyproject.toml``, checked
in CI; this test adds what a layers contract does not: no two modules of the package,
in any layer, import each other through any chain.
"""

from __future__ import annotations

import grimp


def _cycles(graph: grimp.ImportGraph) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = 0
    for root in sorted(graph.modules):
        if root in index:
            continue
        work = [(root, iter(sorted(graph.find_modules_directly_imported_by(root))))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in graph.modules:
                    continue
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph.find_modules_directly_imported_by(w)))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
    return out


def test_the_package_has_no_import_circle() -> None:
    graph = grimp.build_graph("aacas")
    assert len(graph.modules) > 50
    assert _cycles(graph) == []


def test_the_cycle_finder_finds_a_circle() -> None:
    graph = grimp.ImportGraph()
    for m in ("p", "p.a", "p.b", "p.c"):
        graph.add_module(m)
    graph.add_import(importer="p.a", imported="p.b")
    graph.add_import(importer="p.b", imported="p.c")
    assert _cycles(graph) == []
    graph.add_import(importer="p.c", imported="p.a")
    assert _cycles(graph) == [["p.a", "p.b", "p.c"]]


def _fresh(code: str) -> str:
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return out.stdout.strip()


def test_the_command_line_starts_without_the_heavy_libraries() -> None:
    loaded = _fresh(
        "import sys, aacas.cli; "
        "print(sorted(m for m in ('numpy', 'xarray', 'numba', 'matplotlib', 'zarr', 'scipy', "
        "'pydantic', 'dask') if m in sys.modules))"
    )
    assert loaded == "[]"


def test_the_accessor_is_there_whichever_is_imported_first() -> None:
    check = "print(hasattr(xarray.Dataset(), 'aacas'))"
    assert _fresh(f"import aacas, xarray; {check}") == "True"
    assert _fresh(f"import xarray, aacas; {check}") == "True"
    assert _fresh("import aacas; print(aacas.Scenario.__name__, aacas.experiments.__name__)") == (
        "Scenario aacas.studies.experiments"
    )
