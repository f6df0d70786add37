"""The fast engine: the closed-loop step traced from the controller's parts into CasADi, run on
its VM or as compiled C (docs/performance.md)."""

from ...errors import EngineNotice
from .compiler import CompileError, cache_dir, find_compiler
from .loading import ENGINES, Engine, EngineFallbackWarning, default_engine, load_program
from .program import TRACED_PARTS, Program, UntraceableError, build_program, parameter_vector
from .rolled import FastController, FastPlant, roll

__all__ = [
    "ENGINES",
    "TRACED_PARTS",
    "CompileError",
    "Engine",
    "EngineFallbackWarning",
    "EngineNotice",
    "FastController",
    "FastPlant",
    "Program",
    "UntraceableError",
    "build_program",
    "cache_dir",
    "default_engine",
    "find_compiler",
    "load_program",
    "parameter_vector",
    "roll",
]
