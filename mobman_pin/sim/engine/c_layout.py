"""The compiled loop's C interface, declared once: the ``Spec`` the loop reads (``csrc/limited.c``)
and the ``Collision`` its kernel reads (``csrc/collision.c``), each a table of ``(C type, names,
comment)`` here. The ctypes structures Python fills and the C header the sources include
(``mobman_layout.h``, written beside them when the library is compiled, its text part of the
library's key) are both generated from the tables, so that the two sides cannot disagree."""

from __future__ import annotations

import ctypes
from typing import Any

from .compiler import GeneratedHeader

__all__ = [
    "COLLISION_FIELDS",
    "HEADER",
    "MAX_COLLISION_GROUPS",
    "SPEC_FIELDS",
    "CollisionStruct",
    "SpecStruct",
]

#: Most groups of collision pairs one limit may have (a smallest distance recorded for each).
MAX_COLLISION_GROUPS = 4

#: ``Collision`` (csrc/collision.c): the convex-pairs kernel's bodies and pairs.
COLLISION_FIELDS: tuple[tuple[str, tuple[str, ...], str], ...] = (
    ("int", ("n_bodies", "n_pairs"), ""),
    ("const int *", ("slot", "offset"), "each body's joint slot and first vertex"),
    ("const double *", ("points",), "vertices in their joint's frame, xyz"),
    ("const int *", ("nb_start", "nb"), "each vertex's neighbours: nb[nb_start[v] .. nb_start[v + 1])"),
    ("const double *", ("centre", "radius"), "bounding spheres, in the joint's frame"),
    ("const double *", ("box_centre", "box_axes", "box_half"), "oriented boxes in the joint's frame"),
    ("const int *", ("pair_a", "pair_b"), ""),
    ("const double *", ("dmin",), ""),
    ("int", ("n_groups",), "the pairs' groups (self, world): a smallest distance recorded for each"),
    ("const int *", ("pair_group",), "(n_pairs) each pair's group"),
    ("double", ("activation", "alpha"), ""),
    ("int *", ("warm",), "(WARM n_pairs) each pair's last simplex, GJK's next start (a warm start)"),
    ("double *", ("dir",), "(3 n_pairs) each pair's last v (0: none yet), the first direction searched"),
    ("double *", ("centre_w",), "(3 n_bodies) scratch: the spheres' centres in the world"),
)

#: ``Spec`` (csrc/limited.c): what the loop needs to know.
SPEC_FIELDS: tuple[tuple[str, tuple[str, ...], str], ...] = (
    ("int", ("nx", "nqh", "n", "h", "m", "k", "nlim", "fallback"), ""),
    ("const int *", ("priority", "owner"), "(k) each row's priority and limit"),
    ("const double *", ("lim",), "(n) the actuators' box"),
    ("const double *", ("A", "internal"), "(h × n) Sᵀ E and (n × n) I − (Sᵀ E)⁺ Sᵀ E, or NULL"),
    ("double", ("internal_weight",), ""),
    (
        "int",
        ("o_Tlaw", "o_P", "o_tau", "o_JMi", "o_b", "o_G", "o_hb", "o_Minv", "o_CG", "o_J", "o_Jdz", "o_uT"),
        "offsets of the slots of mobman_limited's output",
    ),
    ("int", ("o_extra", "n_extra", "n_out"), ""),
    (
        "int",
        ("n_row",),
        "the record: [q ż | T | T_law | active, task_error, relaxed | rows active (nlim) | extra]",
    ),
    (
        "int",
        ("n_obs", "o_obs"),
        "the observer's state [d, ż, M, C + G, τ, has τ, t] (0: none; the carried T_prev follows "
        "it), its next value",
    ),
    ("int", ("o_CGp",), "the plant's C + G (the model's, without the observer's estimate)"),
    ("int", ("mechanism", "o_CGa", "o_ff", "o_fb", "o_N"), "QP, SCALE (its allocated parts) or NO_LIMITER"),
    ("int", ("o_obs_tau",), "the torque's offset in the observer's state"),
    ("const Collision *", ("collision",), "the loop kernel's bodies and pairs, or NULL"),
    ("int", ("o_slots", "n_pairs", "collision_owner", "collision_priority"), "its joints' data; its rows"),
    ("const double *", ("p_plant",), "the plant's parameters (its own inertias: mobman_plant_own), or NULL"),
    ("int", ("n_p",), ""),
    (
        "int (*{})(void *ctx, const double *T, double *x)",
        ("plant_step",),
        "another plant in place of the ideal one (MuJoCo's mm_mujoco_step), or NULL: it steps x's "
        "(q, ż) under T and returns 0, or its failure (the loop then stops, PLANT_FAILED)",
    ),
    ("void *", ("plant_ctx",), ""),
)


def _ctype(c: str, structs: dict[str, Any]) -> Any:
    """The ctypes type of a C type of the tables."""
    if "(*" in c or c == "void *":
        return ctypes.c_void_p
    base = c.replace("const ", "").replace("*", "").strip()
    kind = {"int": ctypes.c_int, "double": ctypes.c_double, **structs}[base]
    return ctypes.POINTER(kind) if "*" in c else kind


def _structure(name: str, table: tuple, structs: dict[str, Any]) -> type[ctypes.Structure]:
    fields = [(n, _ctype(c, structs)) for c, names, _ in table for n in names]
    doc = f"``{name}`` of the C loop, generated from its table (:mod:`~mobman_pin.sim.engine.c_layout`)."
    return type(f"{name}Struct", (ctypes.Structure,), {"_fields_": fields, "__doc__": doc})


def _c_struct(name: str, table: tuple) -> str:
    lines = [f"typedef struct {name} {{"]
    for c, names, comment in table:
        for n in names:
            decl = c.format(n) if "{}" in c else f"{c}{'' if c.endswith('*') else ' '}{n}"
            lines.append(f"    {decl};")
        if comment:
            lines[-1] += f" /* {comment} */"
    lines.append(f"}} {name};")
    return "\n".join(lines)


#: ``Collision`` as ctypes.
CollisionStruct = _structure("Collision", COLLISION_FIELDS, {})
#: ``Spec`` as ctypes.
SpecStruct = _structure("Spec", SPEC_FIELDS, {"Collision": CollisionStruct})

#: The C header both sources include.
HEADER = GeneratedHeader(
    "mobman_layout.h",
    "/* Generated from mobman_pin/sim/engine/c_layout.py's tables when the library is compiled. */\n"
    "#ifndef MOBMAN_LAYOUT_H\n#define MOBMAN_LAYOUT_H\n"
    f"#define MAX_GROUPS {MAX_COLLISION_GROUPS}\n"
    f"{_c_struct('Collision', COLLISION_FIELDS)}\n\n{_c_struct('Spec', SPEC_FIELDS)}\n#endif\n",
)
