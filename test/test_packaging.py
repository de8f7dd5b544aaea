"""package.xml against the code (a ``rosdep check``-style review, REP 149): every third-party module that
``uav_isac_ros/`` or ``msg_adapters/`` imports is declared (a rosdep key, or a ``pypi: NAME`` comment where
rosdistro has no key), every test import is a declared run or test dependency, nothing declared is stale;
one version (package.xml's, read by setup.py, heading CHANGELOG.rst); LICENSE is the Apache-2.0 text."""
from __future__ import annotations

import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FIRST_PARTY = {"uav_isac_ros", "msg_adapters"}

# top-level module -> how package.xml declares it: a rosdep key (an <exec_depend>/<test_depend>), or
# "pypi:NAME" (a comment naming the PyPI package: rosdistro has no key for it)
MODULE_KEYS = {
    # ROS 2 packages (their rosdep key is the package name)
    "rclpy": "rclpy", "rcl_interfaces": "rcl_interfaces", "lifecycle_msgs": "lifecycle_msgs",
    "builtin_interfaces": "builtin_interfaces", "std_msgs": "std_msgs", "std_srvs": "std_srvs",
    "geometry_msgs": "geometry_msgs", "nav_msgs": "nav_msgs", "diagnostic_msgs": "diagnostic_msgs",
    "sensor_msgs": "sensor_msgs", "trajectory_msgs": "trajectory_msgs", "ament_index_python": "ament_index_python",
    "rosgraph_msgs": "rosgraph_msgs",
    # Python packages with a rosdep key (rosdistro rosdep/python.yaml)
    "numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml", "matplotlib": "python3-matplotlib",
    "casadi": "casadi-pip", "cvxpy": "python3-cvxpy-pip", "pymap3d": "python3-pymap3d",
    # PyPI only
    "clarabel": "pypi:clarabel", "dask": "pypi:dask", "distributed": "pypi:distributed", "rotorpy": "pypi:rotorpy",
    # test dependencies
    "pytest": "python3-pytest", "hypothesis": "python3-hypothesis", "jsonschema": "python3-jsonschema",
    "geojson": "python3-geojson", "shapely": "python3-shapely", "pymavlink": "python3-pymavlink-pip",
}
# imported only when present (a feature that is off without it): not a dependency, named in a comment
OPTIONAL_MODULES = {"tqdm": "jobs/progress.py draws tqdm's bar only when importlib finds tqdm"}
# PyPI-only runtime imports that setup.py deliberately leaves out of install_requires, with the Makefile line that
# installs them (its declared dependencies are not the ones the package uses: see setup.py's comment)
NO_DEPS_PYPI = {"rotorpy": "pip install --quiet --no-deps -c constraints.txt rotorpy==3.0.0"}
# declared dependencies the code uses without importing them by name
INDIRECT_KEYS = {
    "lifecycle_msgs": "rclpy.lifecycle's services of the managed nodes",
    "pypi:clarabel": "the cone solver the SCP methods name (solver='CLARABEL')",
    "python3-ruff-pip": "make lint / make test run ruff",
    "python3-colcon-common-extensions": "test/ros/test_ros_packaging.py runs colcon",
}


def _imports(roots: list[Path], base: Path = ROOT) -> dict[str, set[str]]:
    """Top-level module -> files (relative to ``base``), for every absolute import in the .py files under ``roots``."""
    found: dict[str, set[str]] = {}
    for root in roots:
        for path in sorted(root.rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.Import):
                    names = [alias.name for alias in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names = [node.module]
                else:
                    continue
                for name in names:
                    found.setdefault(name.split(".")[0], set()).add(str(path.relative_to(base)))
    return found


def _third_party(found: dict[str, set[str]], roots: list[Path]) -> dict[str, set[str]]:
    local = {p.stem for root in roots for p in root.rglob("*.py")}  # helpers beside the tests (stored_cases)
    return {m: f for m, f in found.items()
            if m not in sys.stdlib_module_names and m not in FIRST_PARTY and m not in local}


def _package_xml() -> tuple[ET.Element, dict[str, set[str]], list[str]]:
    """The root, the declared keys per dependency tag, and the text of every comment."""
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    root = ET.parse(ROOT / "package.xml", parser).getroot()
    tags = ("depend", "exec_depend", "build_depend", "test_depend", "buildtool_depend")
    declared = {tag: {e.text.strip() for e in root.iter(tag)} for tag in tags}
    comments = [e.text for e in root.iter() if e.tag is ET.Comment]
    return root, declared, comments


def _pypi_named(comments: list[str]) -> set[str]:
    return {f"pypi:{name}" for text in comments for name in re.findall(r"pypi:\s*([A-Za-z0-9_.-]+)", text)}


def _check(imports: dict[str, set[str]], declared: set[str]) -> list[str]:
    problems = []
    for module, files in sorted(imports.items()):
        if module in OPTIONAL_MODULES:
            continue
        key = MODULE_KEYS.get(module)
        if key is None:
            problems.append(f"{module} (imported by {sorted(files)[0]}) has no entry in MODULE_KEYS: find its "
                            "rosdep key (rosdistro rosdep/python.yaml) or its PyPI name, declare it in package.xml")
        elif key not in declared:
            problems.append(f"{module} (imported by {sorted(files)[0]}) is not declared in package.xml as {key}")
    return problems


def test_every_runtime_import_is_an_exec_dependency_of_package_xml():
    roots = [ROOT / "uav_isac_ros", ROOT / "msg_adapters"]
    imports = _third_party(_imports(roots), roots)
    _, declared, comments = _package_xml()
    run = declared["exec_depend"] | declared["depend"] | _pypi_named(comments)
    assert "numpy" in imports and "rclpy" in imports  # the scan sees the package
    assert _check(imports, run) == []
    # a PyPI-only dependency has no rosdep key to install it: pip must (setup.py's install_requires)
    required = {re.split(r"[<>=~!\[ ;]", r, maxsplit=1)[0].lower() for r in _install_requires()}
    pypi_only = {MODULE_KEYS[m].removeprefix("pypi:") for m in imports if MODULE_KEYS.get(m, "").startswith("pypi:")}
    makefile = (ROOT / "Makefile").read_text()
    for name, line in NO_DEPS_PYPI.items():
        assert line in makefile, f"{name}: left out of install_requires, but the Makefile does not run '{line}'"
        assert name not in required, f"{name}: in install_requires and in NO_DEPS_PYPI"
    missing = pypi_only - required - set(NO_DEPS_PYPI)
    assert pypi_only and not missing, f"PyPI-only imports missing from setup.py: {missing}"


def _install_requires() -> list[str]:
    call = next(n for n in ast.walk(ast.parse((ROOT / "setup.py").read_text()))
                if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "setup")
    (kw,) = [k for k in call.keywords if k.arg == "install_requires"]
    return [ast.literal_eval(e) for e in kw.value.elts]


def test_every_test_import_is_a_run_or_test_dependency():
    roots = [ROOT / "test"]
    imports = _third_party(_imports(roots), roots)
    _, declared, comments = _package_xml()
    every = declared["exec_depend"] | declared["depend"] | declared["test_depend"] | _pypi_named(comments)
    assert "pytest" in imports
    assert _check(imports, every) == []


def test_nothing_declared_is_stale_and_optional_modules_are_named():
    roots = [ROOT / "uav_isac_ros", ROOT / "msg_adapters", ROOT / "test"]
    used = {MODULE_KEYS[m] for m in _third_party(_imports(roots), roots) if m in MODULE_KEYS}
    _, declared, comments = _package_xml()
    every = set().union(*declared.values()) | _pypi_named(comments)
    stale = sorted(every - used - set(INDIRECT_KEYS))
    assert stale == [], f"declared in package.xml but imported nowhere (or add it to INDIRECT_KEYS with why): {stale}"
    text = " ".join(comments)
    for module in OPTIONAL_MODULES:
        assert re.search(rf"\boptional\b.*\b{module}\b", text), f"package.xml names no optional {module}"


def test_the_check_fails_on_an_undeclared_import(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "mod.py").write_text("import numpy\nfrom torch import nn\nimport os\nfrom . import sibling\n")
    imports = _third_party(_imports([pkg], base=tmp_path), [pkg])
    assert set(imports) == {"numpy", "torch"}
    problems = _check(imports, {"python3-numpy"})
    assert len(problems) == 1 and problems[0].startswith("torch ")
    assert _check({"numpy": {"x.py"}}, set())[0].startswith("numpy (imported by x.py) is not declared")


def test_package_xml_is_format_3_with_a_real_maintainer_and_a_license_file():
    root, _, _ = _package_xml()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == "uav_isac_ros"
    (maintainer,) = root.findall("maintainer")
    email = maintainer.get("email")
    assert re.fullmatch(r"[^@\s]+@[^@\s]+\.[a-z]{2,}", email) and not email.endswith((".invalid", ".example", ".test"))
    (lic,) = root.findall("license")
    assert lic.text == "Apache-2.0" and lic.get("file") == "LICENSE"
    text = (ROOT / "LICENSE").read_text()
    assert "Apache License" in text and "Version 2.0, January 2004" in text
    assert "END OF TERMS AND CONDITIONS" in text and text.count("\n") >= 200  # the full text, not a notice
    assert root.find("export/build_type").text == "ament_python"
    catkin_pkg = pytest.importorskip("catkin_pkg.package")  # colcon's own reader of package.xml (the test extra)
    warnings: list[str] = []
    package = catkin_pkg.parse_package(ROOT, warnings=warnings)
    package.validate()
    assert warnings == [] and package.version == root.findtext("version")


def test_one_version_package_xml_setup_py_and_the_changelog():
    root, _, _ = _package_xml()
    version = root.findtext("version")
    assert re.fullmatch(r"\d+\.\d+\.\d+", version)
    setup_py = (ROOT / "setup.py").read_text()
    call = next(n for n in ast.walk(ast.parse(setup_py)) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "setup")
    (kw,) = [k for k in call.keywords if k.arg == "version"]
    assert not isinstance(kw.value, ast.Constant), "setup.py writes a version of its own: read package.xml's"
    namespace: dict = {"__file__": str(ROOT / "setup.py")}
    source = setup_py.split("\nsetup(", 1)[0]  # everything before the setup() call: imports and the reader
    exec(compile(source, "setup.py", "exec"), namespace)  # noqa: S102 - the project's own setup.py
    assert namespace["package_xml_version"]() == version
    assert not re.search(r"__version__\s*=\s*['\"]", (ROOT / "uav_isac_ros" / "__init__.py").read_text())
    # catkin-style: the newest released section is this version (a Forthcoming section may come before it)
    releases = re.findall(r"^(\d+\.\d+\.\d+) \(\d{4}-\d{2}-\d{2}\)\n-+$", (ROOT / "CHANGELOG.rst").read_text(), re.M)
    assert releases and releases[0] == version


@pytest.mark.parametrize("name", ["LICENSE", "CHANGELOG.rst"])
def test_setup_py_installs_the_license_and_the_changelog(name):
    assert (ROOT / name).is_file()
    assert f'"{name}"' in (ROOT / "setup.py").read_text()
