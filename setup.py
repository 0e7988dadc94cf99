"""Package layout that pyproject.toml cannot express: grammars/ ships as tiarapost.grammars, and
the joint mode's two C kernels (docs/native.md) are built as extension modules."""
from setuptools import Extension, find_packages, setup
from setuptools.command.build_ext import build_ext


class _BuildExt(build_ext):
    """IEEE arithmetic as written: no fused multiply-add contraction (gcc contracts by default
    where the target has FMA, e.g. aarch64), so the kernels give the bits of Python's floats."""

    def build_extensions(self):
        if self.compiler.compiler_type == "msvc":
            flags = ["/O2", "/fp:precise"]
        else:
            flags = ["-O3", "-ffp-contract=off", "-fno-fast-math", "-std=c99"]
        for ext in self.extensions:
            ext.extra_compile_args = flags
        super().build_extensions()


setup(
    packages=find_packages(include=["tiarapost", "tiarapost.*"]) + ["tiarapost.grammars"],
    package_dir={"tiarapost.grammars": "grammars"},
    package_data={
        "tiarapost.grammars": ["*.lark"],
        "tiarapost.machine": ["data/*.toml"],
        "tiarapost.report": ["foxglove_schemas.json"],
    },
    include_package_data=False,
    ext_modules=[
        Extension("tiarapost.interp._cplan", ["tiarapost/interp/_cplan.c"]),
        Extension("tiarapost.interp._ceval", ["tiarapost/interp/_ceval.c"]),
    ],
    cmdclass={"build_ext": _BuildExt},
)
