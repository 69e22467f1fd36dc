"""Package layout: ``dexplore`` (the library), ``dexplore_kernels`` (the top-level
``kernels/`` folder: pure Warp kernels) and ``dexplore_assets`` (the top-level ``assets/``
folder: hand models, object hulls, the bundled MoCap corpus)."""

from setuptools import find_packages, setup

packages = find_packages(include=["dexplore", "dexplore.*"])
packages += ["dexplore_kernels"] + [f"dexplore_kernels.{p}" for p in find_packages("kernels")]
packages += ["dexplore_assets"]

setup(
    packages=packages,
    package_dir={"dexplore_kernels": "kernels", "dexplore_assets": "assets"},
    package_data={"dexplore_assets": ["**/*"]},
    include_package_data=True,
)
