"""The package layout keeps its rules: imports run from higher layers to lower ones only, no
module uses another's private names, and ``import vrr`` stays cheap (docs/layout in README)."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "vrr"

#: The layers, lowest first; a module may import from its own layer or lower ones. Within a
#: package the order of its modules is the order listed (a module may import those before it).
LAYERS = [
    ["vrr.errors", "vrr.checks", "vrr.files", "vrr.color"],
    ["vrr.wavefront.zernike", "vrr.wavefront.coefficients", "vrr.wavefront.measurements",
     "vrr.wavefront.fit", "vrr.wavefront.population"],
    ["vrr.optics.chromatic", "vrr.optics.stiles_crawford", "vrr.optics.psf",
     "vrr.optics.bank_cache", "vrr.optics.focus",
     "vrr.optics.eye", "vrr.optics.pupil", "vrr.optics.camera", "vrr.optics.eye_optics",
     "vrr.optics.lens", "vrr.optics.raytrace"],
    ["vrr.scenes.io", "vrr.scenes.scene", "vrr.scenes.layers"],
    ["vrr.engine.slicing", "vrr.engine.blur", "vrr.engine.strips", "vrr.engine.composite",
     "vrr.engine.tiles"],
    ["vrr.lightfield.field", "vrr.lightfield.resample", "vrr.lightfield.formats",
     "vrr.lightfield.aperture", "vrr.lightfield.synthetic", "vrr.lightfield.depth",
     "vrr.lightfield.views", "vrr.lightfield.refocus", "vrr.lightfield.eye",
     "vrr.lightfield.heidrich", "vrr.lightfield"],
    ["vrr.methods.common", "vrr.methods.quality", "vrr.methods.slices", "vrr.methods.potmesil",
     "vrr.methods.rokita", "vrr.methods.shinya", "vrr.methods.reference", "vrr.methods",
     "vrr.methods.compare"],
    ["vrr.population.summaries", "vrr.population.cohort", "vrr.population",
     "vrr.report.optotypes", "vrr.report.clinic", "vrr.report.page", "vrr.report"],
    ["vrr.cli.common", "vrr.cli.fit", "vrr.cli.lightfield_eye", "vrr.cli.render",
     "vrr.cli.lightfield", "vrr.cli.cohort", "vrr.cli.report", "vrr.cli.main", "vrr.cli",
     "vrr.cli.__main__", "vrr.__main__"],
]
RANK = {name: (i, j) for i, layer in enumerate(LAYERS) for j, name in enumerate(layer)}
PACKAGES = {"vrr.wavefront", "vrr.optics", "vrr.scenes", "vrr.engine", "vrr.methods", "vrr.cli",
            "vrr.lightfield", "vrr.population", "vrr.report"}


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        yield name, path


def _imports(path):
    """(module imported, names imported from it, line) for every import, top level or not."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module, [a.name for a in node.names], node.lineno
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, [], node.lineno


def test_every_module_has_a_place_in_the_layers():
    missing = [name for name, _ in _modules() if name not in RANK and name != "vrr"
               and name not in PACKAGES]
    assert not missing, f"add these modules to LAYERS: {missing}"


def test_imports_run_from_higher_layers_to_lower_ones():
    wrong = []
    for name, path in _modules():
        if name not in RANK:
            continue
        for module, names, line in _imports(path):
            targets = [module] + [f"{module}.{n}" for n in names]
            for target in targets:
                if target in RANK and target != name and RANK[target] > RANK[name]:
                    wrong.append(f"{path.relative_to(ROOT)}:{line} imports {target}")
    assert not wrong, "\n".join(wrong)


def test_no_private_name_crosses_a_module():
    files = [p for _, p in _modules()] + sorted((ROOT / "tests").glob("*.py")) \
        + sorted((ROOT / "benchmarks").glob("*.py")) + sorted((ROOT / "examples").glob("*.py")) \
        + sorted((ROOT / "wavefronts").glob("*.py"))
    wrong = []
    for path in files:
        for module, names, line in _imports(path):
            if not module.startswith("vrr"):
                continue
            private = [n for n in names if n.startswith("_") and not n.startswith("__")]
            if private or any(part.startswith("_") and not part.startswith("__")
                              for part in module.split(".")):
                wrong.append(f"{path.relative_to(ROOT)}:{line} from {module} import {private}")
        text = path.read_text(encoding="utf-8")
        tree = ast.parse(text)
        for node in ast.walk(tree):  # attribute access: vrr.something._private, alias._private
            if (isinstance(node, ast.Attribute) and node.attr.startswith("_")
                    and not node.attr.startswith("__") and isinstance(node.value, ast.Name)
                    and node.value.id in _module_aliases(tree)):
                wrong.append(f"{path.relative_to(ROOT)}:{node.lineno} uses "
                             f"{node.value.id}.{node.attr}")
    assert not wrong, "\n".join(wrong)


def _module_aliases(tree):
    """Names bound to vrr modules in this file (``import vrr.x as y``, ``from vrr import x``)."""
    aliases = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("vrr"):
                    aliases.add(a.asname or a.name.split(".")[0])
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("vrr"):
            for a in node.names:
                if f"{node.module}.{a.name}" in RANK or f"vrr.{a.name}" in PACKAGES:
                    aliases.add(a.asname or a.name)
    return aliases


def test_modules_stay_short_or_say_why():
    long = []
    for _, path in _modules():
        lines = path.read_text(encoding="utf-8").splitlines()
        if len(lines) > 550 and "(one module:" not in lines[0] and "long:" not in lines[0]:
            long.append(f"{path.relative_to(ROOT)}: {len(lines)} lines")
    assert not long, "split these or give the reason in the first line: " + "; ".join(long)


@pytest.mark.parametrize("name", ["Eye", "simulate", "load_scene", "psf", "fit", "ThinLens",
                                  "EyeOptics", "write_image", "render", "compare", "Scene"])
def test_the_facade_names_the_api(name):
    import vrr

    assert name in dir(vrr)
    assert callable(getattr(vrr, name))


def test_import_vrr_is_cheap():
    code = ("import sys, vrr; heavy = [m for m in ('colour', 'matplotlib', 'scipy', 'OpenImageIO',"
            " 'nlopt', 'skimage', 'vrr.optics') if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_a_render_imports_no_plotting_library():
    code = ("import sys, numpy as np, vrr; s = vrr.scene_from_arrays(np.ones((8, 8, 3)), "
            "np.full((8, 8), 2.0), fov_deg=2.0); vrr.simulate(s, None, pupil_mm=3.0, "
            "accommodation_d=0.5, monochromatic_nm=555.0); print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
