"""Maps the top-level folders into the ``earthcut`` namespace.

Each folder (``executive/``, ``model/``, ...) becomes ``earthcut.<folder>``; its
subpackages are discovered with ``find_packages`` so new ones need no edit here.
"""

from setuptools import find_packages, setup

ROOTS = ("executive", "behaviours", "backends", "plugins", "model", "missions", "bench")

packages: list[str] = []
package_dir: dict[str, str] = {}
for root in ROOTS:
    package_dir[f"earthcut.{root}"] = root
    packages.append(f"earthcut.{root}")
    packages.extend(f"earthcut.{root}.{sub}" for sub in find_packages(root))

setup(
    packages=packages,
    package_dir=package_dir,
    package_data={"earthcut.missions": ["*.yaml", "machines/*.yaml", "terrain/*", "landscapes/*.yaml",
                                        "sweeps/*.yaml", "landxml/*.yaml", "landxml/*.xml", "landxml/*.py"],
                  "earthcut.backends.can": ["*.dbc", "data/*.json"]},
    include_package_data=True,
)
