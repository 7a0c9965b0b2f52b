"""The control-law contract (controller_fmu/contract.py), held for every law of gains.json at once.

What is law-specific (the equations) is tested in tests/test_<law>_law.py; here is what every law
owes the FMU wrapper and the in-process loop: complete declarations, unique FMU variable names,
gain presets for every vehicle, named results, h = 0, purity, reset, the saved state, the checks
of the constructor preamble, and kernels that read their tuples by field name.
"""

from __future__ import annotations

import ast
import inspect
import json
import math
import sys
import textwrap

import numpy as np
import pytest

from controller_fmu.contract import COMMANDS, COMMON_PARAMETERS, INPUTS, ControlLaw, LawStep
from controller_fmu.laws import gain_preset, law_class, law_names
from controller_fmu.reference import TRAJECTORIES, reference
from plant_fmu.compiled import python_of
from plant_fmu.slave_base import UNITS
from plant_fmu.vehicles import MODEL_PARAMETER_NAMES, load_vehicle, vehicle_names

CR = load_vehicle("cranger")
#: samples (measurement, reference, a state drawn per law) of a moving vehicle near the path
SAMPLES = [((1.3, 0.4, 0.9, 0.25, -0.05, 0.03), tuple(reference("linear", 4.0))),
           ((0.2, 1.9, -2.8, -0.12, 0.04, -0.2), tuple(reference("complex", 31.0))),
           ((0.7, 0.7, math.pi / 4, 0.0, 0.0, 0.0), tuple(reference("linear", 0.0)))]

#: the FMU variable names of the paper's laws: renaming one breaks every user's --set and mapping
FMU_NAMES = {
    "bsiqv": (("g1", "g2", "k", "delta", "mu1", "mu2", "beta1", "beta2", "rho1", "rho2"),
              ("delta_sign", "lambda2_literal", "zeta_dot_method", "anti_windup"),
              ("int_zeta1e", "int_zeta3e", "w1_hat", "w2c_hat"),
              ("x_e", "y_e", "S1", "S2", "zeta1_d", "zeta3_d", "w1_hat", "w2_hat", "tau_u_demand", "tau_r_demand")),
    "gismc": (("kx", "kpsi", "lambda1", "lambda2", "Gamma1", "Gamma2", "beta1", "beta2"),
              ("switching", "anti_windup"),
              ("int_ue", "int_re", "u_e0", "r_e0", "latched", "w1_hat", "w2_hat"),
              ("x_e", "y_e", "psi_e", "u_d", "r_d", "S1", "S2", "w1_hat", "w2_hat", "tau_u_demand", "tau_r_demand")),
    "adsmc": (("k1", "k2", "k3", "c1", "c2", "ks1", "ks2", "ws1", "ws2"),
              ("guidance", "accel_filter_ms", "switching", "anti_windup"),
              ("tau_u", "tau_r", "w1_hat", "w2_hat", "z_u", "z_v", "z_r", "latched"),
              ("x_e", "y_e", "psi_e", "u_d", "r_d", "S1", "S2", "w1_hat", "w2_hat", "tau_u_demand", "tau_r_demand")),
}


def make(name, vehicle="cranger", trajectory="linear", **kw):
    return law_class(name)(load_vehicle(vehicle), gain_preset(name, vehicle, trajectory), **kw)


def some_state(law, seed):
    """A state with distinct, moderately sized values (flags such as 'latched' get 1.0)."""
    rng = np.random.default_rng(seed)
    vals = [1.0 if n == "latched" else float(v) for n, v in zip(law.STATES, rng.uniform(0.05, 0.6, len(law.STATES)))]
    return law.State._make(vals)


def snapshot(obj):
    """A deep, comparable copy of an object's attributes (numpy arrays as lists)."""
    def conv(v):
        if isinstance(v, np.ndarray):
            return ("array", v.tolist())
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return type(v).__name__, [conv(x) for x in v]
        return repr(v)
    return {k: conv(v) for k, v in vars(obj).items()}


def check_declarations(L):
    """The declarations every law owes the FMU wrapper (also used for the law of tests/laws/test_fourth_law.py)."""
    assert isinstance(L.TITLE, str) and L.TITLE
    for names in (L.GAINS, L.STATES, L.MONITORS):
        assert isinstance(names, tuple) and all(isinstance(n, str) and n.isidentifier() for n in names)
        assert len(set(names)) == len(names)
    assert set(L.GAIN_UNITS) == set(L.GAINS) == set(L.GAIN_DOC)
    assert set(L.MONITOR_UNITS) == set(L.MONITORS) == set(L.MONITOR_DOC)
    assert all(u in UNITS for u in (*L.GAIN_UNITS.values(), *L.MONITOR_UNITS.values()))
    assert all(isinstance(d, str) and d for d in (*L.GAIN_DOC.values(), *L.MONITOR_DOC.values()))
    assert all(isinstance(default, int) and isinstance(doc, str) and doc for default, doc in L.OPTIONS.values())
    # one FMU: every variable name once
    fmu_names = [*INPUTS, *COMMANDS, *L.MONITORS, *L.GAINS, *L.OPTIONS, *COMMON_PARAMETERS, *MODEL_PARAMETER_NAMES]
    assert len(fmu_names) == len(set(fmu_names)), sorted(n for n in fmu_names if fmu_names.count(n) > 1)
    assert L.State._fields == L.STATES and L.Monitors._fields == L.MONITORS


def check_behaviour(law):
    """Named results, h = 0, purity, reset and the saved state, on the SAMPLES."""
    assert isinstance(law, ControlLaw)
    state0 = law.reset()
    assert state0._fields == law.STATES and all(v == 0.0 for v in state0)
    before = snapshot(law)
    for k, (meas, ref) in enumerate(SAMPLES):
        state = some_state(law, k) if k else state0
        out = law.step(meas, ref, state, 0.05)
        assert isinstance(out, LawStep)
        assert out.state._fields == law.STATES and out.monitors._fields == law.MONITORS
        assert all(type(v) is float and math.isfinite(v) for v in (out.tau_u, out.tau_r, *out.state, *out.monitors))
        assert abs(out.tau_u) <= law.nominal.tau_u_max and abs(out.tau_r) <= law.nominal.tau_r_max
        # h = 0: the state stays, the command and the monitors are those of the step
        out0 = law.step(meas, ref, state, 0.0)
        assert out0.state == state and (out0.tau_u, out0.tau_r, out0.monitors) == (out.tau_u, out.tau_r, out.monitors)
        # pure: the same answer again, also from plain sequences
        assert law.step(list(meas), list(ref), list(state), 0.05) == out
        # the saved state (FMU get/set goes through JSON) comes back equal
        assert law.state_from(json.loads(json.dumps(out.state))) == out.state
    assert snapshot(law) == before
    with pytest.raises(ValueError, match="values"):
        law.state_from([0.0] * (len(law.STATES) + 1))
    if law.STATES:
        with pytest.raises(ValueError, match=law.STATES[-1]):
            law.state_from([0.0] * (len(law.STATES) - 1) + [float("nan")])


@pytest.mark.parametrize("name", law_names())
def test_declarations_are_complete_and_the_fmu_names_unique(name):
    check_declarations(law_class(name))


@pytest.mark.parametrize("name", sorted(FMU_NAMES))
def test_fmu_variable_names_of_the_paper_laws_are_unchanged(name):
    L = law_class(name)
    assert (L.GAINS, tuple(L.OPTIONS), L.STATES, L.MONITORS) == FMU_NAMES[name]


@pytest.mark.parametrize("name", law_names())
def test_every_vehicle_and_trajectory_has_a_complete_gain_preset(name):
    L = law_class(name)
    for vehicle in vehicle_names():
        for trajectory in TRAJECTORIES:
            gains = gain_preset(name, vehicle, trajectory)
            assert set(L.GAINS) <= set(gains), (vehicle, trajectory)
            L(load_vehicle(vehicle), gains)


@pytest.mark.parametrize("name", law_names())
def test_step_gives_named_results_keeps_the_state_at_h0_and_is_pure(name):
    check_behaviour(make(name))


@pytest.mark.parametrize("name", law_names())
def test_the_constructor_preamble_rejects_bad_setups_naming_the_culprit(name):
    L = law_class(name)
    gains = gain_preset(name, "cranger", "linear")
    first = L.GAINS[0]
    with pytest.raises(ValueError, match=f"gain {first} missing"):
        L(CR, {k: v for k, v in gains.items() if k != first})
    with pytest.raises(ValueError, match=f"gain {L.GAINS[-1]} = nan"):
        L(CR, {**gains, L.GAINS[-1]: float("nan")})
    for g in L.POSITIVE:
        with pytest.raises(ValueError, match=f"gain {g} = 0.0 must be > 0"):
            L(CR, {**gains, g: 0.0})
    for g in L.NONNEGATIVE:
        with pytest.raises(ValueError, match=f"gain {g} = -1.0 must be >= 0"):
            L(CR, {**gains, g: -1.0})
    with pytest.raises(ValueError, match="W = -0.1"):
        L(CR, gains, W=-0.1)
    with pytest.raises(ValueError, match="s23 = 0"):
        L(CR, gains, s23=0)
    with pytest.raises(ValueError, match="unknown option 'no_such_option'"):
        L(CR, gains, no_such_option=1)
    for opt in L.OPTIONS:
        for bad in (2.5, True, 10_000):
            with pytest.raises(ValueError, match=f"option {opt} = {bad!r} must be"):
                L(CR, gains, **{opt: bad})


# -- kernels read their tuples by field name ------------------------------------------------------

def _unpacked_names(fn, source_name):
    """Target names of every ``a, b, ... = <source_name>`` in ``fn``."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(python_of(fn))))
    found = []
    for node in ast.walk(tree):
        if (isinstance(node, ast.Assign) and isinstance(node.value, ast.Name) and node.value.id == source_name
                and isinstance(node.targets[0], ast.Tuple)):
            found.append(tuple(e.id for e in node.targets[0].elts))
    return found


def _constructor_args(fn, cls_name):
    """Argument names of every call ``cls_name(a, b, ...)`` made of plain names in ``fn``."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(python_of(fn))))
    return [tuple(a.id for a in node.args) for node in ast.walk(tree)
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == cls_name
            and all(isinstance(a, ast.Name) for a in node.args)]


def _returned_state(fn):
    """The names in the third element (the new state) of the kernel's return tuple."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(python_of(fn))))
    rets = [n for n in ast.walk(tree) if isinstance(n, ast.Return) and isinstance(n.value, ast.Tuple)]
    assert len(rets) == 1
    return tuple(e.id for e in rets[0].value.elts[2].elts)


def _constant_reads(fn):
    """Every read of the constants in ``fn``: (bound name or None, field) for each ``c[CI.<field>]``."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(python_of(fn))))
    reads, bound = [], set()

    def field(node):
        if (isinstance(node, ast.Subscript) and isinstance(node.value, ast.Name) and node.value.id == "c"
                and isinstance(node.slice, ast.Attribute) and isinstance(node.slice.value, ast.Name)):
            return node.slice.value.id, node.slice.attr
        return None

    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and len(node.targets) == 1:
            target, value = node.targets[0], node.value
            pairs = (zip(target.elts, value.elts) if isinstance(target, ast.Tuple) and isinstance(value, ast.Tuple)
                     else [(target, value)])
            for t, v in pairs:
                f = field(v)
                if f is not None:
                    reads.append((t.id if isinstance(t, ast.Name) else None, f))
                    bound.add(id(v))
    for node in ast.walk(tree):
        f = field(node)
        if f is not None and id(node) not in bound:
            reads.append((None, f))
        if isinstance(node, ast.Name) and node.id == "c" and isinstance(node.ctx, ast.Store):
            reads.append(("c is rebound", ("", "")))
    return reads


@pytest.mark.parametrize("name", [n for n in law_names() if law_class(n).kernel is not None])
def test_kernels_read_their_constants_by_name_and_build_their_tuples_in_field_order(name):
    """The constants are read by name (``x = c[CI.x]``, the local named as the field: a mixed-up pair such as
    ``mu1 = c[CI.mu2]`` fails here), through the law module's own index ``CI``; the contract's tuples
    (measurement, reference, state) are unpacked in their fixed order, and Terms(...) and the returned state
    list the NamedTuple's fields in order."""
    L = law_class(name)
    module = sys.modules[L.__module__]
    assert module.CI == module.Constants._make(range(len(module.Constants._fields)))
    for fn in (L.kernel, L.evaluate):
        reads = _constant_reads(fn)
        assert reads, f"{fn.__name__} reads no constants"
        for bound, (index, field) in reads:
            assert index == "CI" and field in module.Constants._fields, (fn.__name__, bound, index, field)
            assert bound is None or bound == field, (fn.__name__, bound, field)
        assert not _unpacked_names(fn, "c"), f"{fn.__name__} unpacks its constants by position"
        for source, fields in (("meas", INPUTS[:6]), ("ref", INPUTS[6:]), ("state", L.STATES)):
            for names in _unpacked_names(fn, source):
                assert names == fields, (fn.__name__, source)
    args = _constructor_args(L.evaluate, "Terms")
    assert args == [module.Terms._fields]
    assert _returned_state(L.kernel) == L.STATES
    # the constants the law built are the ones the kernel gets
    law = make(name)
    assert list(law.kernel_constants) == [float(v) for v in law.constants]
    assert law.constants._fields == module.Constants._fields


def test_the_options_are_spelled_alike_across_laws():
    """One spelling per option that several laws have (anti_windup, not antiwindup beside anti_windup)."""
    seen = {}
    for name in law_names():
        for opt in law_class(name).OPTIONS:
            seen.setdefault(opt.replace("_", ""), set()).add(opt)
    assert all(len(spellings) == 1 for spellings in seen.values()), seen
    assert {"anti_windup"} == seen["antiwindup"]


def test_bsiqv_adaptation_gains_carry_their_units(fmus):
    """mu1, mu2 of eq. 46 (dw_hat/dt = |S|/mu, w1 in N, w2c in N.m): m/N and rad/(N.m), in the FMU too (was "1")."""
    from fmpy import read_model_description

    from controller_fmu.bsiqv import Law
    from plant_fmu.slave_base import UNITS

    assert Law.GAIN_UNITS["mu1"] == "m/N" and Law.GAIN_UNITS["mu2"] == "rad/(N.m)"
    assert UNITS["m/N"] == {"kg": -1, "s": 2}                      # m / (kg m s^-2)
    assert UNITS["rad/(N.m)"] == {"rad": 1, "kg": -1, "m": -2, "s": 2}
    md = read_model_description(str(fmus / "bsiqv.fmu"))
    units = {v.name: v.unit or (v.declaredType.unit if v.declaredType else None) for v in md.modelVariables}
    assert units["mu1"] == "m/N" and units["mu2"] == "rad/(N.m)"
