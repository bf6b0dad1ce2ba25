"""Package list for setuptools (the rest of the metadata is in pyproject.toml).

The shipped presets live in the top-level static_presets/ folder, where users
read and copy them; the wheel installs them as octarm_app/static_presets/,
which `octarm_app.io.presets` reads, and its sweeps/ folder (sweep files,
`octarm_app.sweeps.spec`) as octarm_app/static_presets/sweeps/.
"""

from setuptools import find_packages, setup

setup(
    packages=find_packages(include=["octarm_app", "octarm_app.*"]) + ["octarm_app.static_presets"],
    package_dir={"octarm_app.static_presets": "static_presets"},
    # py.typed: the package's type hints are part of its API (PEP 561).
    package_data={"octarm_app": ["py.typed"], "octarm_app.static_presets": ["*.toml", "sweeps/*.toml"]},
)
