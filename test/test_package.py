"""package.xml, setup.py and setup.cfg describe the same package, and the install matches."""

import ast
import configparser
import importlib
import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path

from timing import scaled

REPO = Path(__file__).resolve().parents[1]
PKG = "wifi_loop_closure"


def _setup_call() -> dict:
    """The keyword arguments of setup() and the module-level constants of setup.py."""
    tree = ast.parse((REPO / "setup.py").read_text())
    consts = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name):
            try:
                consts[node.targets[0].id] = ast.literal_eval(node.value)
            except ValueError:
                pass
    return consts


def _package_xml(path: Path) -> ET.Element:
    return ET.parse(path).getroot()


def test_names_and_versions_agree():
    root = _package_xml(REPO / "package.xml")
    assert root.findtext("name") == PKG
    assert (REPO / "resource" / PKG).is_file()
    setup_src = (REPO / "setup.py").read_text()
    assert f'PACKAGE = "{PKG}"' in setup_src
    version = re.search(r'version="([^"]+)"', setup_src).group(1)
    assert root.findtext("version") == version
    msgs = _package_xml(REPO / "msg_defs" / "package.xml")
    assert msgs.findtext("name") == "wifi_loop_closure_msgs"
    assert msgs.findtext("version") == version
    assert root.find("export/build_type").text == "ament_python"
    assert msgs.find("export/build_type").text == "ament_cmake"


def test_setup_cfg_installs_scripts_where_ros2_run_looks():
    cfg = configparser.ConfigParser()
    cfg.read(REPO / "setup.cfg")
    assert cfg["develop"]["script_dir"] == f"$base/lib/{PKG}"
    assert cfg["install"]["install_scripts"] == f"$base/lib/{PKG}"


def test_entry_points_import():
    entry_points = _setup_call()["ENTRY_POINTS"]
    assert any(e.startswith("wifi-lc = ") for e in entry_points)
    for spec in entry_points:
        name, target = (s.strip() for s in spec.split("="))
        module, func = target.split(":")
        assert callable(getattr(importlib.import_module(module), func)), spec


def test_data_files_cover_config_and_launch():
    src = (REPO / "setup.py").read_text()
    for folder, pattern in (("config", "*.yaml"), ("config", "*.rviz"), ("launch", "*.launch.py")):
        assert f'glob("{folder}/{pattern}")' in src
    assert list((REPO / "config").glob("*.yaml")), "config/ holds the params files"


def test_installed_share_matches_sources():
    share = REPO / "install" / PKG / "share" / PKG
    assert (share / "package.xml").exists()
    for folder, pattern in (("config", "*.yaml"), ("config", "*.rviz"), ("launch", "*.launch.py")):
        src = sorted(p.name for p in (REPO / folder).glob(pattern))
        installed = (
            sorted(p.name for p in (share / folder).glob(pattern))
            if (share / folder).exists()
            else []
        )
        assert installed == src, f"install/ is stale for {folder}/: run make setup"
    scripts = REPO / "install" / PKG / "lib" / PKG
    for spec in _setup_call()["ENTRY_POINTS"]:
        assert (scripts / spec.split("=")[0].strip()).exists(), spec


def test_ros_message_imports_are_declared_dependencies():
    """Every ROS package whose messages the code imports is a dependency in package.xml."""
    root = _package_xml(REPO / "package.xml")
    deps = {e.text for e in root if e.tag.endswith("depend")}
    imported = set()
    for path in (REPO / PKG).rglob("*.py"):
        imported |= set(
            re.findall(r"^\s*(?:from|import)\s+(\w+)\.(?:msg|srv)\b", path.read_text(), re.M)
        )
        if re.search(r"^\s*import rclpy|^\s*from rclpy", path.read_text(), re.M):
            imported.add("rclpy")
    missing = imported - deps
    assert not missing, f"package.xml lacks dependencies on {sorted(missing)}"


def test_interface_package_declares_what_its_messages_use():
    root = _package_xml(REPO / "msg_defs" / "package.xml")
    deps = {e.text for e in root if e.tag.endswith("depend")}
    used = set()
    for msg in (REPO / "msg_defs" / "msg").glob("*.msg"):
        used |= set(re.findall(r"^(\w+)/\w+", msg.read_text(), re.M))
    assert used <= deps, sorted(used - deps)
    cmake = (REPO / "msg_defs" / "CMakeLists.txt").read_text()
    for msg in (REPO / "msg_defs" / "msg").glob("*.msg"):
        assert f'"msg/{msg.name}"' in cmake
    assert root.find("member_of_group").text == "rosidl_interface_packages"


# --- rosdep: every dependency is a key that resolves on a stock Jazzy install ----------------
ROSDEP_KEYS = REPO / "test" / "data" / "rosdep_keys.yaml"
# Third-party modules the package imports -> the dependency (rosdep key) that provides them,
# or None where no usable key exists and docs/nodes.md tells the user to pip-install it.
PYTHON_MODULE_KEYS = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "tqdm": "python3-tqdm",
    "rosbags": "python3-rosbags-pip",
    "tf2_ros": "tf2_ros_py",
    "diagnostic_updater": "diagnostic_updater",
    "ament_index_python": "ament_index_python",
    "launch": "launch",
    "launch_ros": "launch_ros",
    "gtsam": None,
    "rich": None,
    "evo": None,
    "mcap": None,
    "numba": None,
}


def _recorded_keys() -> tuple[set[str], dict[str, str]]:
    import yaml

    data = yaml.safe_load(ROSDEP_KEYS.read_text())
    return set(data["ros_packages"]) | set(data["system_keys"]), data["not_usable"]


def _dependencies(path: Path) -> set[str]:
    return {e.text.strip() for e in _package_xml(path) if e.tag.endswith("depend")}


def test_every_dependency_is_a_recorded_rosdep_key():
    """`rosdep check` would report nothing unknown: each dependency of both package.xml files
    is a key recorded from rosdistro, or a package of this repository."""
    keys, not_usable = _recorded_keys()
    own = {
        _package_xml(REPO / "package.xml").findtext("name"),
        _package_xml(REPO / "msg_defs" / "package.xml").findtext("name"),
    }
    for xml in (REPO / "package.xml", REPO / "msg_defs" / "package.xml"):
        deps = _dependencies(xml)
        unknown = deps - keys - own
        assert not unknown, f"{xml.relative_to(REPO)}: not rosdep keys: {sorted(unknown)}"
        assert not deps & set(not_usable), f"{xml.relative_to(REPO)}: {deps & set(not_usable)}"


def test_tf2_python_module_comes_from_tf2_ros_py():
    deps = _dependencies(REPO / "package.xml")
    assert "tf2_ros_py" in deps and "tf2_ros" not in deps


def test_every_third_party_import_has_a_dependency_or_documented_pip_install():
    deps = _dependencies(REPO / "package.xml")
    stdlib = set(__import__("sys").stdlib_module_names)
    imported = set()
    for path in [*(REPO / PKG).rglob("*.py"), *(REPO / "launch").glob("*.py")]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                imported.add(node.module.split(".")[0])
    ros_msgs = {m for m in imported if m in deps}  # message packages, rclpy: checked above
    third_party = imported - stdlib - ros_msgs - {PKG, "wifi_loop_closure_msgs", "__future__"}
    unmapped = third_party - set(PYTHON_MODULE_KEYS)
    assert not unmapped, f"imports without a known dependency: {sorted(unmapped)}"
    nodes_md = (REPO / "docs" / "nodes.md").read_text()
    for module in sorted(third_party):
        key = PYTHON_MODULE_KEYS[module]
        if key is None:
            assert re.search(rf"pip install [^\n]*\b{module}\b", nodes_md), (
                f"{module} has no rosdep key: docs/nodes.md must say to pip-install it"
            )
        else:
            assert key in deps, f"package.xml lacks {key} (for `import {module}`)"


def _ros2_run_path(package: str, executable: str) -> Path:
    """What `ros2 run PACKAGE EXECUTABLE` executes (ros2run's lookup): an executable file
    named EXECUTABLE in <package prefix from the ament index>/lib/PACKAGE."""
    from ament_index_python.packages import get_package_prefix

    path = Path(get_package_prefix(package)) / "lib" / package / executable
    assert path.is_file() and os.access(path, os.X_OK), f"ros2 run would not find {path}"
    return path


def test_ros2_run_wifi_lc_works_from_the_install_prefix(tmp_path):
    """`ros2 run wifi_loop_closure wifi-lc ...` runs the CLI from install/, outside the source
    tree (cwd elsewhere, so nothing is imported from the checkout by accident)."""
    import subprocess

    exe = _ros2_run_path(PKG, "wifi-lc")
    for args in (["--version"], ["process", "--help"], ["parse", "--help"]):
        out = subprocess.run(
            [str(exe), *args], cwd=tmp_path, capture_output=True, text=True, timeout=scaled(60)
        )
        assert out.returncode == 0, (args, out.stderr)
    for spec in _setup_call()["ENTRY_POINTS"]:
        _ros2_run_path(PKG, spec.split("=")[0].strip())
