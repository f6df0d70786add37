"""Package discovery (everything else is in pyproject.toml).

Every subpackage of ``mobman_pin`` is found, not listed by hand; the robot descriptions live at
the top of the repository (``urdf/``) and install as ``mobman_pin.urdf``, so that
``load_paper_robot()`` finds them wherever the package is installed.
"""

from setuptools import find_packages, setup

setup(
    packages=[*find_packages(include=["mobman_pin", "mobman_pin.*"]), "mobman_pin.urdf"],
    package_dir={"mobman_pin.urdf": "urdf"},
)
