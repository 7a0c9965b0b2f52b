"""The translator of the native builds on its own (orchestrator/build/translate.py): Python to C99, bit for bit.

Kernels of the laws, the plant and the sources, translated alone, compiled with the native builds' flags
(orchestrator/build/native.py: -O2 -ffp-contract=off) and run on random and edge arguments, give the Python's
results bit for bit (hex floats compared); Python's semantics where C's differ (float %, min/max order,
and/or laziness and value, integer division, loop variables); untranslatable code is refused naming its line.
"""

from __future__ import annotations

import inspect
import linecache
import math
import random
import subprocess

import numpy as np
import pytest

from orchestrator.build.native import CFLAGS, NATIVE_DIR, find_compiler

LAWS = ("bsiqv", "gismc", "adsmc")
VEHICLES = ("cranger", "ropos_c1", "ropos_c2")
#: uniform ranges of the random inputs (wider than the paper's, still where the laws are defined)
CONTROLLER_INPUTS = {"x": (-5, 5), "y": (-5, 5), "psi": (-4, 4), "u": (-1, 1), "v": (-0.5, 0.5), "r": (-0.5, 0.5),
                     "x_d": (-5, 5), "y_d": (-5, 5), "xd_dot": (-0.5, 0.5), "yd_dot": (-0.5, 0.5),
                     "xd_ddot": (-0.05, 0.05), "yd_ddot": (-0.05, 0.05)}
#: per law: its option variants (each gives the kernel other constants)
VARIANTS = {"bsiqv": [{}, {"anti_windup": 1}, {"delta_sign": -1}, {"zeta_dot_method": 1}, {"lambda2_literal": 1}],
            "gismc": [{}, {"switching": 1}, {"anti_windup": 0}],
            "adsmc": [{}, {"guidance": 0}, {"accel_filter_ms": 0}, {"accel_filter_ms": 20}, {"switching": 1},
                      {"anti_windup": 0}]}


# -- the translator alone ----------------------------------------------------------------------------

HARNESS_PRELUDE = """
#include <stdio.h>
#include <stdlib.h>
typedef struct {
    int raised; char exc_name[48]; char message[512]; char failure[512]; double sf[1]; long long si[1];
} ModelData;
static void model_log_error(const ModelData *d, const char *category, const char *msg)
{ (void)d; (void)category; (void)msg; }
#include "iqv_runtime.h"
"""


def translate_kernel(fn, args):
    """C for ``fn`` called with arguments shaped like ``args`` (floats, ints, bools, tuples, a constants
    tuple as an array), reading them from ``in[]`` and printing its result's numbers in hex."""
    from orchestrator.build.translate import Dyn, Translator, Tup, leaves

    flat: list = []

    def bind(a):
        if isinstance(a, np.ndarray):                      # kernel constants: an array
            base = len(flat)
            flat.extend(float(x) for x in a)
            return Dyn(f"(in + {base})", "A", len(a))
        if isinstance(a, tuple):
            return Tup(tuple(bind(x) for x in a))
        kind = "B" if isinstance(a, bool) else "I" if isinstance(a, int) else "F"
        flat.append(a)
        expr = f"in[{len(flat) - 1}]"
        return Dyn({"F": expr, "I": f"((long long){expr})", "B": f"((int){expr})"}[kind], kind)

    params = list(inspect.signature(fn.__wrapped__ if hasattr(fn, "__wrapped__") else fn).parameters)
    tr = Translator()
    f = tr.entry("harness", fn, {p: bind(a) for p, a in zip(params, args)}, [("in", "A")])
    n_out = len(leaves(f.ret)) if f.ret is not None else 0
    kinds = [x.ty for x in leaves(f.ret)] if f.ret is not None else []
    if f.ret is not None and isinstance(f.ret, Dyn):
        prints = ['printf("%a\\n", (double)r);']
        call = f"{tr.ret_ctype(f.ret)} r = {f.name}(&inst, in);"
    else:
        call = f"{tr.ret_ctype(f.ret)} r = {f.name}(&inst, in);" if n_out else f"{f.name}(&inst, in);"
        prints = [f'printf("%a\\n", (double)r.v{i});' for i in range(n_out)]
    body = "\n      ".join(prints)
    main = (f"int main(void) {{\n  static ModelData inst; double in[{max(len(flat), 1)}]; int n, k, j;\n"
            "  if (scanf(\"%d\", &n) != 1) return 2;\n"
            f"  for (k = 0; k < n; k++) {{\n    for (j = 0; j < {len(flat)}; j++)\n"
            "      if (scanf(\"%la\", &in[j]) != 1) return 3;\n"
            f"    {{ {call}\n      {body} }}\n  }}\n  return 0;\n}}\n")
    return HARNESS_PRELUDE + tr.c_code() + "\n" + main, flat, f.ret, kinds


def flat_args(args) -> list:
    """The numbers of an argument tuple in the order translate_kernel reads them from ``in[]``."""
    out: list = []
    for a in args:
        if isinstance(a, (tuple, np.ndarray)):
            out += flat_args(tuple(a)) if isinstance(a, tuple) else [float(x) for x in a]
        else:
            out.append(a)
    return out


def run_kernel(tmp_path, fn, arg_sets):
    """Results of the C translation of ``fn`` for each argument tuple (as floats, in leaf order), and its shape."""
    src, _, shape, kinds = translate_kernel(fn, arg_sets[0])
    c = tmp_path / "k.c"
    c.write_text(src)
    exe = tmp_path / "k"
    flags = [f for f in CFLAGS if f not in ("-shared", "-fPIC", "-fvisibility=hidden")]
    res = subprocess.run([*find_compiler().command, *flags, f"-I{NATIVE_DIR}", str(c), "-o", str(exe), "-lm"],
                         capture_output=True, text=True)
    assert res.returncode == 0 and "warning" not in res.stderr, res.stderr[-3000:]
    lines = [str(len(arg_sets))]
    for args in arg_sets:
        lines.append(" ".join(float(x).hex() for x in flat_args(args)))
    out = subprocess.run([str(exe)], input="\n".join(lines) + "\n", capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    values = [float.fromhex(v) for v in out.stdout.split()]
    n = len(values) // len(arg_sets)
    return [values[k * n:(k + 1) * n] for k in range(len(arg_sets))], shape, kinds


def flatten_like(value, shape):
    """The Python result's numbers at the dynamic places of the C result's shape (static places checked)."""
    from orchestrator.build.translate import Dyn, Static, Tup

    if isinstance(shape, Dyn):
        return [float(value)]
    if isinstance(shape, Static):
        assert value == shape.value and type(value) is type(shape.value), (value, shape.value)
        return []
    if isinstance(shape, Tup):
        assert len(value) == len(shape.items)
        return [x for v, s in zip(value, shape.items) for x in flatten_like(v, s)]
    raise AssertionError(f"unexpected shape {shape!r}")


def same_bits(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) == math.copysign(1, b))


def check_kernel(tmp_path, fn, arg_sets):
    from plant_fmu.compiled import python_of

    got, shape, _ = run_kernel(tmp_path, fn, arg_sets)
    bad = []
    for args, c in zip(arg_sets, got):
        py = python_of(fn)(*[tuple(float(x) for x in a) if isinstance(a, np.ndarray) else a for a in args])
        want = flatten_like(py, shape)
        assert len(want) == len(c)
        bad += [(args, i, w, g) for i, (w, g) in enumerate(zip(want, c)) if not same_bits(w, g)]
    assert not bad, f"{len(bad)} results differ, first: {bad[0]}"
    return len(arg_sets)


def test_python_semantics_where_c_differs(tmp_path):
    """float %, min/max (order and signed zeros), and/or (value and laziness), int division, a loop variable
    read after the loop, a comprehension over a loop variable, assert (at run time and at build time): the C
    gives what Python gives."""
    src = '''
def probe(a: float, b: float, n: int) -> tuple:
    assert n >= 0, "n must not be negative"
    assert isinstance(n, int)
    s = 0.0
    for i in range(n):
        s += a * i
    m = a % b
    lo = min(a, b, 0.0)
    hi = max(-0.0, a)
    both = a and b
    either = (a > 1.0) or (b < -1.0)
    q = n / 3
    vals = tuple(float(k) * a for k in (1, 2, 3))
    return (s, m, lo, hi, both, either, q, vals, -n, abs(a), (a > 0.0) - (a < 0.0))
'''
    ns: dict = {}
    exec(compile(src, str(tmp_path / "semantics.py"), "exec"), ns)   # noqa: S102  (our own test source)
    (tmp_path / "semantics.py").write_text(src)
    linecache.updatecache(str(tmp_path / "semantics.py"))
    fn = ns["probe"]
    rng = random.Random(7)
    specials = [0.0, -0.0, 1.0, -1.0, 5.5, -5.5, 1e-300, 3.0, math.inf, -math.inf]
    args = [(a, b, n) for a in specials for b in specials if b != 0.0 for n in (0, 1, 4)]
    args += [(rng.uniform(-10, 10), rng.choice([-1, 1]) * rng.uniform(0.1, 7), rng.randint(0, 9)) for _ in range(300)]
    assert check_kernel(tmp_path, fn, args) == len(args)


def test_the_common_kernels_on_random_and_edge_arguments(tmp_path):
    from controller_fmu.common import reference_kinematics, wrap_angle
    from controller_fmu.reference import path_at
    from plant_fmu.disturbance import paper_disturbance

    rng = random.Random(1)
    edges = [0.0, -0.0, math.pi, -math.pi, 2 * math.pi, -2 * math.pi, 1e-17, 7 * math.pi, -3.5 * math.pi, 1e6]
    check_kernel(tmp_path, wrap_angle, [(a,) for a in edges] + [(rng.uniform(-50, 50),) for _ in range(2000)])
    rk = [(rng.uniform(-4, 4), *(rng.uniform(-0.5, 0.5) * rng.choice([0, 1e-7, 1]) for _ in range(4)))
          for _ in range(2000)]
    check_kernel(tmp_path, reference_kinematics, [(0.3, 0.0, 0.0, 0.1, 0.0), (0.3, 1e-7, 0.0, 0.0, 0.0)] + rk)
    check_kernel(tmp_path, path_at, [(rng.randint(0, 1), rng.uniform(0, 200), rng.uniform(-5, 5), rng.uniform(-2, 2),
                                      rng.uniform(-2, 2)) for _ in range(1000)])
    check_kernel(tmp_path, paper_disturbance, [(rng.uniform(0, 500), rng.uniform(-2, 2)) for _ in range(1000)])


@pytest.mark.parametrize("name", LAWS)
def test_each_law_kernel_on_random_states_bit_for_bit(tmp_path, name):
    """The law's step kernel (and everything it calls) alone, with its constants from the Python Law, on random
    measurements, references, states and steps (h = 0 included): the C's numbers are the Python's, every bit."""
    from controller_fmu.laws import gain_preset, law_class
    from plant_fmu.vehicles import load_vehicle

    L = law_class(name)
    rng = np.random.default_rng(3)
    arg_sets = []
    for vehicle in VEHICLES:
        p = load_vehicle(vehicle)
        for opts in VARIANTS[name]:
            law_opts = {k: v for k, v in opts.items() if k in L.OPTIONS}
            law = L(p, gain_preset(name, vehicle, "linear"), **law_opts)
            c = np.array(law.kernel_constants, dtype=float)
            for _ in range(60):
                meas = tuple(float(rng.uniform(*CONTROLLER_INPUTS[n])) for n in ("x", "y", "psi", "u", "v", "r"))
                ref = tuple(float(rng.uniform(*CONTROLLER_INPUTS[n]))
                            for n in ("x_d", "y_d", "xd_dot", "yd_dot", "xd_ddot", "yd_ddot"))
                state = tuple(float(v) for v in rng.normal(0.0, 1.0, len(L.STATES)))
                if "latched" in L.STATES:
                    state = tuple(float(rng.integers(0, 2)) if n == "latched" else v for n, v in zip(L.STATES, state))
                arg_sets.append((c, meas, ref, state, float(rng.choice([0.0, 0.05, 0.013]))))
    assert check_kernel(tmp_path, L.kernel, arg_sets) == len(arg_sets)


def test_the_vessel_step_kernel_on_random_states_bit_for_bit(tmp_path):
    from plant_fmu.compiled import kernel_constants
    from plant_fmu.kernels import vessel_constants, vessel_observe, vessel_step
    from plant_fmu.vehicles import load_vehicle

    rng = np.random.default_rng(5)
    arg_sets, obs = [], []
    for vehicle in VEHICLES:
        c = np.array(kernel_constants(vessel_constants(load_vehicle(vehicle))), dtype=float)
        for _ in range(150):
            x = rng.normal(0, [5, 5, 3, 1, 0.5, 0.5])
            forces = rng.normal(0, [80, 10, 20])
            arg_sets.append((c, *map(float, x), *map(float, forces), float(rng.choice([0.05, 0.1, 0.0])),
                             int(rng.integers(0, 12))))
            obs.append((c, *map(float, x[3:])))
    check_kernel(tmp_path, vessel_step, arg_sets)
    check_kernel(tmp_path, vessel_observe, obs)


def test_untranslatable_code_is_refused_naming_the_line(tmp_path):
    from orchestrator.build.translate import Dyn, TranslationError, Translator

    src = "def f(x):\n    s = 'abc'\n    return s.upper() + str(x)\n"
    (tmp_path / "bad.py").write_text(src)
    ns: dict = {}
    exec(compile(src, str(tmp_path / "bad.py"), "exec"), ns)   # noqa: S102
    linecache.updatecache(str(tmp_path / "bad.py"))
    with pytest.raises(TranslationError, match=r"bad\.py:3: str of a run-time float"):
        Translator().entry("f", ns["f"], {"x": Dyn("in[0]", "F")})
