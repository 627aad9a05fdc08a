"""The import contracts of pyproject.toml hold: the layers and no import circle (``make
lint`` checks them too; this keeps ``make test`` alone from passing a tree that imports
upwards or in a circle)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]


def test_layers_contract_is_kept():
    pytest.importorskip("importlinter", reason="import-linter is in the dev extra")
    exe = Path(sys.executable).with_name("lint-imports")
    if not exe.exists():
        pytest.skip("lint-imports is not installed beside this Python")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), *sys.path])}
    proc = subprocess.run(
        [str(exe), "--no-cache"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]


def test_no_import_circle_between_modules():
    """No module reaches itself through its imports, a package's ``__init__`` included.

    The ``acyclic_siblings`` contract compares the children of each package; a circle
    that runs through a package's own ``__init__`` (a module importing the package whose
    ``__init__`` imports that module) joins an ancestor and its descendant, which it does
    not compare. Imports inside functions count, as in the contracts."""
    grimp = pytest.importorskip("grimp", reason="grimp comes with import-linter (dev extra)")
    graph = grimp.build_graph("hiddenkin", cache_dir=None)
    circles = set()
    for importer in sorted(graph.modules):
        for imported in sorted(graph.find_modules_directly_imported_by(importer)):
            if graph.chain_exists(importer=imported, imported=importer):
                back = graph.find_shortest_chain(importer=imported, imported=importer)
                circles.add(" -> ".join((importer, *back)))
    assert not circles, "import circles:\n" + "\n".join(sorted(circles))
