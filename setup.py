"""Package layout that pyproject.toml cannot express: grammars/ ships as tiarapost.grammars."""
from setuptools import find_packages, setup

setup(
    packages=find_packages(include=["tiarapost", "tiarapost.*"]) + ["tiarapost.grammars"],
    package_dir={"tiarapost.grammars": "grammars"},
    package_data={
        "tiarapost.grammars": ["*.lark"],
        "tiarapost.machine": ["data/*.toml"],
        "tiarapost.report": ["foxglove_schemas.json"],
    },
    include_package_data=False,
)
