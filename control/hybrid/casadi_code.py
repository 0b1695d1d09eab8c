"""The controller's CasADi functions as one C99 file, warning-free under -Wall -Wextra -Werror.

The C step calls the controller's CasADi functions compiled from this file
(the binding and the export alike): the QP data, the tool measurement,
the observer and RLS updates, the model terms of the damped hold, and the reference tool
motion. Their C symbols get the ``fp_`` prefix. CasADi's generated functions take
(arg, res, iw, w, mem) and leave some of them unused; each definition gets ``(void)x;`` for
its parameters so that -Wunused-parameter is met without turning warnings off. CasADi's code
has no file-scope mutable data (sparsity patterns are ``static const``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import casadi
import numpy as np

SOURCE = "fp_casadi.c"
HEADER = "fp_casadi.h"
PREFIX = "fp_"


@dataclass(frozen=True)
class CasadiCode:
    """What was written.

    Attributes:
        functions: the generated functions (renamed, ``fp_`` prefix), in order.
        sz_arg, sz_res, sz_iw, sz_w: work sizes that cover every function (CasADi's
            ``sz_arg()`` etc.), for the arrays the controller struct holds.
    """

    functions: tuple[casadi.Function, ...]
    sz_arg: int
    sz_res: int
    sz_iw: int
    sz_w: int


def prefixed(function: casadi.Function) -> casadi.Function:
    """`function` (an SX function) under the name ``fp_<name>``, same inputs and outputs."""
    inputs = function.sx_in()
    return casadi.Function(PREFIX + function.name(), inputs, function.call(inputs), function.name_in(),
                           function.name_out())  # fmt: skip


def _silence_unused_parameters(source: str) -> str:
    """Add ``(void)name;`` for every parameter at the top of each function definition."""
    definition = re.compile(r"^((?:CASADI_SYMBOL_EXPORT )?(?:static )?(?:const )?[\w*]+ \**\w+\(([^()]*)\) \{)$", re.M)

    def add(match: re.Match) -> str:
        parameters = match.group(2).strip()
        if parameters in ("", "void"):
            return match.group(1)
        names = [re.findall(r"(\w+)\s*$", p.strip())[0] for p in parameters.split(",")]
        return match.group(1) + " " + " ".join(f"(void){name};" for name in names)

    return definition.sub(add, source)


def write_casadi_code(functions: Sequence[casadi.Function], directory: Path) -> CasadiCode:
    """Generate `functions` (SX casadi.Functions, renamed here) into ``fp_casadi.c/.h`` in
    `directory`; casadi_int is ``int``, casadi_real ``double``."""
    renamed = tuple(prefixed(f) for f in functions)
    generator = casadi.CodeGenerator(SOURCE, {"with_header": True, "casadi_int": "int", "casadi_real": "double"})
    for function in renamed:
        generator.add(function)
    generator.generate(str(directory) + "/")
    source = directory / SOURCE
    source.write_text(_silence_unused_parameters(source.read_text()))
    sizes = np.array([[f.sz_arg(), f.sz_res(), f.sz_iw(), f.sz_w()] for f in renamed]).max(axis=0)
    return CasadiCode(renamed, *(max(int(x), 1) for x in sizes))
