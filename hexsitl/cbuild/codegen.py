"""C source of the batched step function, generated from the one CasADi model's SX instruction list.

The generator walks the instructions of an SX `casadi.Function` F(x, u, p) -> x_next (for hexsitl
`models.dynamics.discrete_step`), renames CasADi's reused work registers into single-assignment C
variables, merges repeated identical operations (common-subexpression elimination, which does
not change any result: the same operation on the same operands gives the same bits), and emits
one straight-line body that evaluates one body at index j of a structure-of-arrays chunk. The
batch loop around it (hexsitl/csrc/batch.c) transposes chunks of bodies so that the compiler
vectorises the kernel across bodies. Every C symbol carries a unique prefix derived from a hash
of the source (`hexsitl_<12 hex>_`), so two libraries never bind each other's symbols.

Each operation keeps CasADi's own numeric definition (casadi_math): fmin/fmax return the non-NaN
operand, sign(0) = 0, if_else_zero(c, y) = (c == 0 ? 0 : y), comparisons give 0 or 1.
"""

from __future__ import annotations

import hashlib
import math
from collections import Counter
from dataclasses import dataclass, replace
from importlib import resources

import casadi as ca

from hexsitl.errors import SimulationError
from hexsitl.models.dynamics import discrete_step

#: bodies per chunk of the batch loop: one AVX-512 or two AVX2 registers of doubles (measured
#: best of 8, 16, 32 on the realistic model; see docs/performance.md)
DEFAULT_CHUNK = 8

_UNARY = {
    ca.OP_ASSIGN: "{0}", ca.OP_NEG: "(-{0})", ca.OP_SQ: "({0} * {0})", ca.OP_TWICE: "(2.0 * {0})",
    ca.OP_INV: "(1.0 / {0})", ca.OP_NOT: "(double)(!{0})", ca.OP_EXP: "exp({0})",
    ca.OP_LOG: "log({0})", ca.OP_SQRT: "sqrt({0})", ca.OP_SIN: "sin({0})", ca.OP_COS: "cos({0})",
    ca.OP_TAN: "tan({0})", ca.OP_ASIN: "asin({0})", ca.OP_ACOS: "acos({0})",
    ca.OP_ATAN: "atan({0})", ca.OP_FLOOR: "floor({0})", ca.OP_CEIL: "ceil({0})",
    ca.OP_FABS: "fabs({0})", ca.OP_ERF: "erf({0})", ca.OP_SINH: "sinh({0})",
    ca.OP_COSH: "cosh({0})", ca.OP_TANH: "tanh({0})", ca.OP_ASINH: "asinh({0})",
    ca.OP_ACOSH: "acosh({0})", ca.OP_ATANH: "atanh({0})", ca.OP_LOG1P: "log1p({0})",
    ca.OP_EXPM1: "expm1({0})",
    ca.OP_SIGN: "({0} < 0.0 ? -1.0 : ({0} > 0.0 ? 1.0 : {0}))",
}
_BINARY = {
    ca.OP_ADD: "({0} + {1})", ca.OP_SUB: "({0} - {1})", ca.OP_MUL: "({0} * {1})",
    ca.OP_DIV: "({0} / {1})", ca.OP_POW: "pow({0}, {1})", ca.OP_CONSTPOW: "pow({0}, {1})",
    ca.OP_LT: "(double)({0} < {1})", ca.OP_LE: "(double)({0} <= {1})",
    ca.OP_EQ: "(double)({0} == {1})", ca.OP_NE: "(double)({0} != {1})",
    ca.OP_AND: "(double)({0} && {1})", ca.OP_OR: "(double)({0} || {1})",
    ca.OP_FMOD: "fmod({0}, {1})", ca.OP_COPYSIGN: "copysign({0}, {1})",
    ca.OP_ATAN2: "atan2({0}, {1})", ca.OP_HYPOT: "hypot({0}, {1})",
    ca.OP_IF_ELSE_ZERO: "({0} == 0.0 ? 0.0 : {1})",
    # C fmin/fmax semantics (the non-NaN operand wins) as compare-and-select, which vectorises
    ca.OP_FMIN: "({0} < {1} ? {0} : ({1} == {1} ? {1} : {0}))",
    ca.OP_FMAX: "({0} > {1} ? {0} : ({1} == {1} ? {1} : {0}))",
}
_MINMAX = {ca.OP_FMIN: "<", ca.OP_FMAX: ">"}
_COMMUTATIVE = {ca.OP_ADD, ca.OP_MUL, ca.OP_EQ, ca.OP_NE}
_INPUT_ARRAYS = ("xs", "us", "ps")


@dataclass(frozen=True)
class GeneratedSource:
    """C source of one step function with its batch loop.

    Attributes:
        prefix: unique symbol prefix, e.g. "hexsitl_0123456789ab_".
        source: the complete C translation unit (kernel + hexsitl/csrc/pool.c + batch.c).
        nx, nu, np: state, command and parameter sizes of one body.
        chunk: bodies per SIMD chunk.
        substeps: times the kernel runs per step (the command held).
        n_operations: operations in the kernel after merging repeats.
    """

    prefix: str
    source: str
    nx: int
    nu: int
    np: int
    chunk: int
    substeps: int
    n_operations: int

    @property
    def batch_symbol(self) -> str:
        """`void f(const double* x, const double* u, const double* p, double* x_out,
        unsigned char* invalid, long n, int threads)`: N bodies, parameters as rows (N, np)."""
        return self.prefix + "batch"

    @property
    def packed_symbol(self) -> str:
        """The same as `batch_symbol` with parameters packed per chunk: (ceil(N / chunk), np, chunk),
        entry [c, k, j] = p[c * chunk + j, k] (see `hexsitl.simulator.pack_params`)."""
        return self.prefix + "batch_packed"

    @property
    def step_symbol(self) -> str:
        """`void f(const double* x, const double* u, const double* p, double* x_next)` for one body
        (hidden in the simulator library; for code compiled into the same library, e.g. an FMU)."""
        return self.prefix + "step"

    @property
    def sizes_symbol(self) -> str:
        """`void f(long out[5])`: nx, nu, np, chunk, substeps baked into the library."""
        return self.prefix + "sizes"


def _literal(value: float) -> str:
    if math.isnan(value):
        return "NAN"
    if math.isinf(value):
        return "INFINITY" if value > 0 else "(-INFINITY)"
    text = repr(float(value))  # shortest round-trip decimal: C parses it to the same double
    return f"({text})" if text.startswith("-") else text


def _dense_rows(fn: ca.Function, out: bool, index: int) -> list[int]:
    sp = fn.sparsity_out(index) if out else fn.sparsity_in(index)
    if sp.size2() != 1:
        raise SimulationError(f"codegen needs column-vector inputs and outputs, got {sp.size()}")
    return list(sp.row())


def kernel_lines(fn: ca.Function, exact: bool = False) -> tuple[list[str], int]:
    """C statements evaluating `fn` for body j: (lines, operation count after merging repeats).

    Reads input i entry k as `<xs|us|ps>[k * s + j]` and writes output entry k as `xo[k * s + j]`.
    exact=False replaces divisions that share a divisor (1/m, 1/tau, 1/omega_max, 1/|q| in the
    realistic model) by one reciprocal and products, which moves results by about one unit in
    the last place; exact=True keeps CasADi's operation sequence bit for bit.
    Raises SimulationError for an operation this generator does not know (none occur in
    hexsitl's models) or a function that is not an SX function of (x, u, p) -> x_next.
    """
    nodes, stores = _ssa(fn)
    divisors = Counter(key[2] for key in nodes if key[0] == ca.OP_DIV)
    shared = set() if exact else {d for d, uses in divisors.items() if uses > 1}
    names = [f"t{i}" for i in range(len(nodes))]

    def constant(i: int) -> bool:
        return nodes[i][0] == "const" and not math.isnan(float.fromhex(nodes[i][1]))

    lines = []
    for i, key in enumerate(nodes):
        op = key[0]
        if op == "in":
            expression = f"{_INPUT_ARRAYS[key[1]]}[{key[2]} * s + j]"
        elif op == "const":
            expression = _literal(float.fromhex(key[1]))
        elif op in _UNARY:
            expression = _UNARY[op].format(names[key[1]])
        elif op == ca.OP_DIV and key[2] in shared:
            expression = f"({names[key[1]]} * r{key[2]})"
        elif op in _MINMAX and (constant(key[1]) or constant(key[2])):
            # against a number that is not NaN, a plain select is exact: C fmin/fmax return the
            # number when the other operand is NaN, and so does `v < c ? v : c`
            v, c = (key[2], key[1]) if constant(key[1]) else (key[1], key[2])
            expression = f"({names[v]} {_MINMAX[op]} {names[c]} ? {names[v]} : {names[c]})"
        else:
            expression = _BINARY[op].format(names[key[1]], names[key[2]])
        lines.append(f"const double {names[i]} = {expression};")
        if i in shared:
            lines.append(f"const double r{i} = 1.0 / {names[i]};")
    written = {row for row, _ in stores}
    lines += [f"xo[{row} * s + j] = {names[node]};" for row, node in stores]
    lines += [f"xo[{row} * s + j] = 0.0;" for row in range(fn.size1_out(0)) if row not in written]
    return lines, len(nodes)


def _ssa(fn: ca.Function) -> tuple[list[tuple], list[tuple[int, int]]]:
    """fn's instructions as single-assignment nodes with repeats merged, and its output stores.

    A node is ("in", input, row), ("const", float.hex()) or (op, operand node, ...); the
    operands of commutative operations are sorted so that a + b and b + a merge.
    """
    if not fn.is_a("SXFunction"):
        raise SimulationError(f"codegen needs an SX function, got {fn.class_name()}")
    if fn.n_in() != 3 or fn.n_out() != 1:
        raise SimulationError(f"codegen needs F(x, u, p) -> x_next, got {fn.n_in()} inputs, "
                              f"{fn.n_out()} outputs")
    in_rows = [_dense_rows(fn, False, i) for i in range(3)]
    out_rows = _dense_rows(fn, True, 0)
    register: dict[int, int] = {}       # CasADi work register -> node index
    seen: dict[tuple, int] = {}         # node -> its index, for merging repeats
    nodes: list[tuple] = []
    stores: list[tuple[int, int]] = []  # (output row, node index)

    def define(key: tuple) -> int:
        if key not in seen:
            seen[key] = len(nodes)
            nodes.append(key)
        return seen[key]

    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        ins, outs = fn.instruction_input(k), fn.instruction_output(k)
        if op == ca.OP_INPUT:
            register[outs[0]] = define(("in", ins[0], in_rows[ins[0]][ins[1]]))
        elif op == ca.OP_OUTPUT:
            stores.append((out_rows[outs[1]], register[ins[0]]))
        elif op == ca.OP_CONST:
            register[outs[0]] = define(("const", float(fn.instruction_constant(k)).hex()))
        elif op in _UNARY:
            register[outs[0]] = define((op, register[ins[0]]))
        elif op in _BINARY:
            a, b = register[ins[0]], register[ins[1]]
            register[outs[0]] = define((op, *sorted((a, b))) if op in _COMMUTATIVE else (op, a, b))
        else:
            raise SimulationError(f"codegen: unsupported CasADi operation {op} in {fn.name()}")
    return nodes, stores


def _template() -> str:
    folder = resources.files("hexsitl") / "csrc"
    return (folder / "pool.c").read_text() + "\n" + (folder / "batch.c").read_text()


def generate(fn: ca.Function, chunk: int = DEFAULT_CHUNK, exact: bool = False,
             substeps: int = 1) -> GeneratedSource:
    """The complete C source (kernel + batch loop) of the SX step function `fn`.

    One step applies `fn` `substeps` times with the same u and p (see kernel_lines for `exact`).
    """
    if int(substeps) != substeps or substeps < 1:
        raise SimulationError(f"substeps must be a positive integer, got {substeps}")
    if chunk < 1 or chunk & (chunk - 1):
        raise SimulationError(f"chunk must be a power of two, got {chunk}")
    lines, count = kernel_lines(fn, exact)
    nx, nu, np_ = fn.size1_in(0), fn.size1_in(1), fn.size1_in(2)
    if fn.size1_out(0) != nx:
        raise SimulationError(f"step function output has {fn.size1_out(0)} entries, state {nx}")
    body = "\n".join("    " + line for line in lines)
    kernel = (
        f"/* kernel of CasADi function {fn.name()}: {count} operations */\n"
        "static inline __attribute__((always_inline)) void HX_NAME(eval)(\n"
        "    const double* restrict xs, const double* restrict us, const double* restrict ps,\n"
        "    double* restrict xo, const long s, const long j)\n"
        "{\n" + body + "\n}\n"
    )
    sizes = (f"#define HX_NX {nx}\n#define HX_NU {nu}\n#define HX_NP {np_}\n"
             f"#define HX_CHUNK {chunk}\n#define HX_SUBSTEPS {int(substeps)}\n")
    template = _template()
    digest = hashlib.sha256((sizes + kernel + template).encode()).hexdigest()[:12]
    prefix = f"hexsitl_{digest}_"
    head = (
        f"/* Generated by hexsitl.cbuild.codegen from {fn.name()}; do not edit. */\n"
        "#include <math.h>\n"
        f"#define HX_PREFIX {prefix}\n"
        "#define HX_CAT2(a, b) a##b\n#define HX_CAT(a, b) HX_CAT2(a, b)\n"
        "#define HX_NAME(s) HX_CAT(HX_PREFIX, s)\n" + sizes
    )
    return GeneratedSource(prefix=prefix, source=head + kernel + "\n" + template, nx=nx, nu=nu,
                           np=np_, chunk=chunk, substeps=int(substeps), n_operations=count)


def step_source(config, n_rotors: int, chunk: int = DEFAULT_CHUNK,
                exact: bool = False) -> GeneratedSource:
    """C source of `models.dynamics.discrete_step(config, n_rotors)` with its batch loop.

    The kernel is the CasADi step of one substep (dt / substeps, substeps = 1), looped in C;
    CasADi's own `discrete_step(config, n)` unrolls the same substeps symbolically, so both run
    the same operations while the C stays small whatever the substep count.
    """
    single = replace(config, dt=config.dt / config.substeps, substeps=1)
    return generate(discrete_step(single, n_rotors), chunk, exact, config.substeps)
