"""Connections and mappings: the same type (numbers of different types only with a stated conversion) and units
consistent under the FMUs' unit definitions (FMI 2.0 section 2.2.2): deg -> rad needs its factor."""

from __future__ import annotations

import math
import types

import pytest
from helpers import REPO, run_cli

from orchestrator.errors import PlanError
from orchestrator.fmu.values import UnitDef
from orchestrator.model.connections import Connection, check_connections
from orchestrator.model.mapping import ComponentView

RAD, DEG = UnitDef((0, 0, 0, 0, 0, 0, 0, 1)), UnitDef((0, 0, 0, 0, 0, 0, 0, 1), math.pi / 180)
UNITS = {"rad": RAD, "deg": DEG, "m": UnitDef((0, 1, 0, 0, 0, 0, 0, 0)), "m/s": UnitDef((0, 1, -1, 0, 0, 0, 0, 0)),
         "N.m": UnitDef((1, 2, -2, 0, 0, 0, 0, 0)), "J": UnitDef((1, 2, -2, 0, 0, 0, 0, 0)),
         "K": UnitDef((0, 0, 0, 0, 1, 0, 0, 0)), "degC": UnitDef((0, 0, 0, 0, 1, 0, 0, 0), 1.0, 273.15)}


def var(name, causality, unit=None, vtype="Real", shape=()):
    return types.SimpleNamespace(name=name, causality=causality, type=vtype, unit=unit, declaredType=None,
                                 shape=shape, variability="continuous", start=None)


def views(src_unit, dst_unit, src_type="Real", dst_type="Real", aliases=None):
    a = ComponentView({"y": var("y", "output", src_unit, src_type)}, None, "a", "a.fmu", UNITS)
    b = ComponentView({"u": var("u", "input", dst_unit, dst_type)}, aliases, "b", "b.fmu", UNITS)
    return {"a": a, "b": b}


@pytest.mark.parametrize("src, dst, gain, offset, refused", [
    ("deg", "rad", 1.0, 0.0, "needs factor 0.01745329252, and the connection states none (a plain renaming)"),
    ("deg", "rad", math.pi / 180, 0.0, None),
    ("deg", "rad", -math.pi / 180, 0.0, None),                      # a sign flip: an axis convention
    ("deg", "rad", 180 / math.pi, 0.0, "the stated factor 57.29577951 does not convert [deg] into [rad]"),
    ("rad", "deg", 180 / math.pi, 0.0, None),
    ("m", "m/s", 1.0, 0.0, "the units differ (m is m, m/s is m.s-1); no factor converts one into the other"),
    ("N.m", "J", 1.0, 0.0, None),                                   # the same unit under two names
    ("m", "m", 2.0, 0.5, None),                                     # equal units: any gain is a convention
    ("degC", "K", 1.0, 0.0, "needs factor 1 and offset 273.15"),
    ("degC", "K", 1.0, 273.15, None),
])
def test_a_connection_states_the_factor_its_units_need(src, dst, gain, offset, refused):
    conn = Connection("a", "y", "b", "u", gain, offset)
    if refused is None:
        assert check_connections(views(src, dst), [conn]) == []
    else:
        with pytest.raises(PlanError) as exc:
            check_connections(views(src, dst), [conn])
        assert refused in str(exc.value) and f"[{src}]" in str(exc.value) and f"[{dst}]" in str(exc.value)


@pytest.mark.parametrize("src_type, dst_type, convert, refused", [
    ("Integer", "Real", False, "Integer -> Real: the types differ; state the conversion"),
    ("Integer", "Real", True, None),
    ("Real", "Integer", True, None),
    ("Boolean", "Real", True, "Boolean -> Real: the types differ, and only numbers convert"),
    ("String", "String", False, None),
])
def test_a_connection_joins_one_type_or_numbers_with_a_stated_conversion(src_type, dst_type, convert, refused):
    conn = Connection("a", "y", "b", "u", convert=convert)
    v = views(None, None, src_type, dst_type)
    if refused is None:
        assert check_connections(v, [conn]) == []
    else:
        with pytest.raises(PlanError, match=refused):
            check_connections(v, [conn])


def test_arrays_connect_only_to_arrays_of_their_shape():
    a = ComponentView({"y": var("y", "output", shape=(3,))}, None, "a")
    b = ComponentView({"u": var("u", "input", shape=(2,))}, None, "b")
    with pytest.raises(PlanError, match=r"the shapes differ \(3 -> 2\)"):
        check_connections({"a": a, "b": b}, [Connection("a", "y", "b", "u")])


def test_the_native_vessel_mapping_without_its_degree_factor_is_refused(fmus, tmp_path):
    # the most likely mistake when plugging in one's own plant: degrees went into radians silently, the run
    # ended 24 m off the path
    from interop.native_vessel.build import build_native_fmu

    native = build_native_fmu("cranger", tmp_path / "native")
    good = (REPO / "interop" / "native_vessel" / "mapping.txt").read_text()
    for label, text, words in (
            ("renamed", good.replace("plant.psi = position[3] pi/180", "plant.psi = position[3]"),
             "position[3] [deg] -> controller.psi [rad]: the units differ; [deg] -> [rad] needs factor 0.01745329252"),
            ("wrong", good.replace("plant.r = velocity[3] pi/180", "plant.r = velocity[3] 180/pi"),
             "velocity[3] [deg/s] -> controller.r [rad/s]: the stated factor 57.29577951 does not convert")):
        mapping = tmp_path / f"{label}.txt"
        mapping.write_text(text)
        res = run_cli("-m", "orchestrator.cli", "cosim", "--plant", str(native), "--map", str(mapping),
                      "--out", str(tmp_path / label), "--no-plots", "-q")
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 1 and len(lines) == 1 and words in lines[0], res.stderr
        assert not (tmp_path / label).exists()
    flipped = tmp_path / "flipped.txt"   # a sign flip is a convention: planned (written as a system), not refused
    flipped.write_text(good.replace("plant.r = velocity[3] pi/180", "plant.r = velocity[3] -pi/180"))
    res = run_cli("-m", "orchestrator.cli", "cosim", "--plant", str(native), "--map", str(flipped),
                  "--write-system", str(tmp_path / "sys"))
    assert res.returncode == 0, res.stderr
