"""tiarapost: CAM post-processor and trajectory compiler for the Tiara hexapod.

The public API is what this module re-exports (resolved lazily, so ``import tiarapost`` and
``tiarapost --help`` stay fast); everything else is private::

    m = tiarapost.load_machine()                                   # design → nominal model
    ik = tiarapost.inverse(m, G, n); fk = tiarapost.forward(m, ik.slides)
    prog = tiarapost.load_program("part.ngc", tiarapost.GcodeSettings.from_machine(m.config))
    report = tiarapost.check_program(m, prog.blocks)
    tiarapost.compile_program(m, prog.blocks, "part.mcap", program_name="part.ngc",
                              program_text=open("part.ngc", "rb").read())
    assert tiarapost.verify_stream("part.mcap").ok
"""
from __future__ import annotations

__version__ = "0.1.0"

from importlib import import_module as _import
from importlib import resources as _resources

# public name -> module that defines it
_EXPORTS = {
    "load_machine": "tiarapost.machine", "Machine": "tiarapost.machine.model",
    "inverse": "tiarapost.kinematics", "forward": "tiarapost.kinematics",
    "pivot_angles": "tiarapost.kinematics", "jacobian": "tiarapost.kinematics",
    "Block": "tiarapost.blocks", "Pose": "tiarapost.blocks", "SampleChunk": "tiarapost.samples",
    "GcodeSettings": "tiarapost.gcode", "load_program": "tiarapost.gcode",
    "check_program": "tiarapost.check",
    "InterpLimits": "tiarapost.interp", "JointInterpolator": "tiarapost.interp",
    "CartesianInterpolator": "tiarapost.interp",
    "CompileOptions": "tiarapost.compiler", "compile_program": "tiarapost.compiler",
    "StreamMeta": "tiarapost.stream", "write_stream": "tiarapost.stream",
    "open_stream": "tiarapost.stream", "verify_stream": "tiarapost.stream",
    "TiaraError": "tiarapost.errors",
}
__all__ = ["__version__", "grammar_text", *_EXPORTS]


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(_import(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'tiarapost' has no attribute {name!r}")


def grammar_text(name: str = "rs274.lark") -> str:
    """The text of a grammar file shipped in ``tiarapost.grammars`` (top-level ``grammars/``)."""
    return _resources.files("tiarapost.grammars").joinpath(name).read_text(encoding="utf-8")
