"""The C/Python boundary: struct mirrors checked against C, and handles that refuse freed states.

Every ctypes mirror of a C struct is checked at import against the layout table the
C library exports (csrc/layout.c); every handle on a C state (contacts, streaming,
self-gravity, the body force, the Hill terms) refuses to be used once REBOUNDx has
freed that state, instead of reading freed memory.
"""

from __future__ import annotations

import ctypes
import gc

import numpy as np
import pytest
import rebound
from conftest import replace_extras_unchecked, shear_box_sim

import ringplug
from ringplug import Frequencies, StaleHandleError, _cstruct
from ringplug._cstruct import LayoutError, c_layout, check_mirror
from ringplug._lib import reboundx

OMEGA = 1.9470496655196e-4           # Saturn at 100,000 km (rad/s)
SATURN = Frequencies(OMEGA, OMEGA, nu=OMEGA)


# --------------------------------------------------------- layout table ---
def test_every_struct_of_the_c_table_has_a_mirror_checked_at_import() -> None:
    import ringplug.contact  # noqa: F401  (the modules that map C structs)
    import ringplug.streaming  # noqa: F401
    table = c_layout()
    assert set(table) == _cstruct.CHECKED
    assert {"rp_contacts_public", "rp_contact_params", "rp_contact_counters",
            "rp_contact_sums", "rp_streaming_public", "rp_streaming_sums", "rp_hill",
            "rp_force_head"} <= set(table)
    # the table is self-consistent: fields inside the struct, in increasing order
    for name, (size, fields) in table.items():
        end = 0
        for field, (off, fsize) in fields.items():
            assert off >= end and off + fsize <= size, (name, field)
            end = off + fsize


class _GoodSums(ctypes.Structure):
    _fields_ = [("samples", ctypes.c_uint64), ("Fz_cross", ctypes.c_double),
                ("Fx_cross", ctypes.c_double), ("virial", ctypes.c_double * 9)]


class _ShortVirial(ctypes.Structure):       # a field of the wrong size
    _fields_ = [("samples", ctypes.c_uint64), ("Fz_cross", ctypes.c_double),
                ("Fx_cross", ctypes.c_double), ("virial", ctypes.c_double * 8)]


class _Swapped(ctypes.Structure):           # two fields in the wrong order
    _fields_ = [("samples", ctypes.c_uint64), ("Fx_cross", ctypes.c_double),
                ("Fz_cross", ctypes.c_double), ("virial", ctypes.c_double * 9)]


class _Missing(ctypes.Structure):           # a C field without its mirror
    _fields_ = [("samples", ctypes.c_uint64), ("Fz_cross", ctypes.c_double),
                ("Fx_cross", ctypes.c_double)]


class _Extra(ctypes.Structure):             # a field C does not have
    _fields_ = [("samples", ctypes.c_uint64), ("Fz_cross", ctypes.c_double),
                ("Fx_cross", ctypes.c_double), ("virial", ctypes.c_double * 9),
                ("Fy_cross", ctypes.c_double)]


class _Narrow(ctypes.Structure):            # int32 where C has uint64: every offset moves
    _fields_ = [("samples", ctypes.c_int32), ("Fz_cross", ctypes.c_double),
                ("Fx_cross", ctypes.c_double), ("virial", ctypes.c_double * 9)]


def test_a_correct_mirror_passes_the_check() -> None:
    check_mirror(_GoodSums, "rp_contact_sums")


@pytest.mark.parametrize("mirror,field", [(_ShortVirial, "virial"), (_Swapped, "Fz_cross"),
                                          (_Missing, "virial"), (_Extra, "Fy_cross"),
                                          (_Narrow, "samples")])
def test_a_wrong_mirror_is_an_import_error_naming_struct_and_field(mirror, field) -> None:
    with pytest.raises(LayoutError, match=f"struct rp_contact_sums.*'{field}'") as e:
        check_mirror(mirror, "rp_contact_sums")
    assert isinstance(e.value, ImportError)
    assert mirror.__name__ in str(e.value)


def test_a_struct_missing_from_the_table_is_refused() -> None:
    with pytest.raises(LayoutError, match="no layout for struct rp_nothing"):
        check_mirror(_GoodSums, "rp_nothing")


def test_a_wrong_struct_size_is_refused() -> None:
    # the same fields, but C padded to a larger size (a trailing field added there)
    size, fields = c_layout()["rp_contact_sums"]
    with pytest.raises(LayoutError, match=f"{ctypes.sizeof(_GoodSums)} bytes in Python"):
        check_mirror(_GoodSums, "rp_contact_sums", {"rp_contact_sums": (size + 8, fields)})


# ------------------------------------------------------ handle lifetimes ---
def _ring(n: int = 20) -> rebound.Simulation:
    sim = shear_box_sim(200.0)
    rng = np.random.default_rng(3)
    for _ in range(n):
        sim.add(m=1000.0, r=1.0, x=rng.uniform(-90, 90), y=rng.uniform(-90, 90),
                z=rng.uniform(-1, 1))
    return sim


def test_contacts_refuse_after_their_force_is_removed() -> None:
    sim = _ring()
    ringplug.attach(sim, SATURN, "ghill")
    sim.dt = 2.5
    c = ringplug.add_contacts(sim, 0.5)
    sim.steps(3)
    assert c.samples == 3
    rebx = sim._extras_ref
    rebx.remove_force(rebx.get_force("ringplug_contacts"))
    for use in (lambda: c.impacts, lambda: c.read_accumulators(), lambda: c.get_state(),
                lambda: setattr(c, "skin", 1.0), lambda: c.omega0):
        with pytest.raises(StaleHandleError, match="no longer hold its contact force"):
            use()
    assert "stale" in repr(c)
    # A new force may reuse the freed address: the old handle still refuses, the new works.
    new = ringplug.add_contacts(sim, 0.5)
    sim.steps(2)
    assert new.samples == 2
    with pytest.raises(StaleHandleError):
        c.samples                                   # noqa: B018


def test_streaming_refuses_after_both_operators_are_removed() -> None:
    sim = _ring()
    ringplug.attach(sim, SATURN, "ghill")
    sim.dt = 2.5
    s = ringplug.add_streaming_flux(sim)
    sim.steps(4)
    rebx = sim._extras_ref
    rebx.remove_operator(rebx.get_operator("ringplug_streaming_start"))
    # one operator still holds the state: the handle works, nothing more is summed
    assert s.peek().steps == 4
    sim.steps(2)
    assert s.peek().steps == 4
    rebx.remove_operator(rebx.get_operator("ringplug_streaming"))   # the state is freed
    for use in (s.peek, s.read_accumulators, s.get_state,
                lambda: s.set_state({"counters_u64": np.zeros(3, np.uint64),
                                     "sums_f64": np.zeros(3)})):
        with pytest.raises(StaleHandleError, match="no longer hold its streaming-flux operators"):
            use()
    assert "stale" in repr(s)


@pytest.mark.parametrize("module", ["cutoff", "basic"])
def test_self_gravity_refuses_after_its_force_is_removed(module: str) -> None:
    sim = _ring()
    ringplug.attach(sim, SATURN, "ghill")
    sim.dt = 2.5
    g = ringplug.add_self_gravity(sim, module, every=2)
    sim.steps(3)
    assert g.refreshes == 2
    rebx = sim._extras_ref
    rebx.remove_force(rebx.get_force("ringplug_gravity"))
    with pytest.raises(StaleHandleError, match="no longer hold its self-gravity force"):
        g.refreshes                                 # noqa: B018
    assert "stale" in repr(g)


def test_body_force_refuses_after_it_is_removed() -> None:
    sim = rebound.Simulation()
    sim.add(m=0.0, x=1e8, vy=1e3)
    body = ringplug.preset("saturn")
    f = ringplug.add_body_force(sim, body)
    assert f.acceleration(1e8, 0.0, 0.0)[0] < 0.0
    rebx = sim._extras_ref
    rebx.remove_force(rebx.get_force("ringplug_body"))
    with pytest.raises(StaleHandleError, match="no longer hold its body force"):
        f.acceleration(1e8, 0.0, 0.0)


@pytest.mark.parametrize("integrator", ["ghill", "rk4", "ias15"])
def test_hill_terms_refuse_after_the_integrator_changes(integrator: str) -> None:
    # ghill/rk4 keep the frequencies in the integrator's state, which REBOUND frees
    # when sim.integrator changes; ias15 in the Hill force, which stops acting.
    sim = _ring(2)
    hill = ringplug.attach(sim, SATURN, integrator)
    sim.integrator = "leapfrog"
    with pytest.raises(StaleHandleError, match="stale.*sim.integrator was changed"):
        hill.frequencies                            # noqa: B018
    with pytest.raises(StaleHandleError, match="stale"):
        hill.frequencies = SATURN


@pytest.mark.parametrize("integrator", ["ghill", "ias15"])
def test_hill_terms_refuse_after_attaching_anew(integrator: str) -> None:
    # attaching anew frees the old guard (and the old Hill force): the old handle
    # must neither read them nor act on the new terms
    sim = _ring(2)
    old = ringplug.attach(sim, SATURN, integrator)
    sim.integrator = "leapfrog"
    new = ringplug.attach(sim, SATURN, integrator)
    assert new.frequencies.Omega == OMEGA
    with pytest.raises(StaleHandleError, match="stale"):
        old.frequencies                             # noqa: B018


def _remove_hill_force(rebx: object) -> None:
    rebx.remove_force(rebx.get_force("ringplug_hill"))


def _remove_guard(rebx: object) -> None:
    for name in ("ringplug_hill_guard_start", "ringplug_hill_guard"):
        rebx.remove_operator(rebx.get_operator(name))


@pytest.mark.parametrize("integrator,remove,message", [
    ("ias15", _remove_hill_force, "Hill force was removed"),
    ("ghill", _remove_guard, "guard operators"),
    ("ias15", _remove_guard, "guard operators")])
def test_hill_terms_refuse_after_their_force_or_guard_is_removed(integrator, remove,
                                                                 message) -> None:
    sim = _ring(2)
    hill = ringplug.attach(sim, SATURN, integrator)
    remove(sim._extras_ref)
    with pytest.raises(StaleHandleError, match=message):
        hill.frequencies                            # noqa: B018


def test_handles_refuse_once_the_extras_are_replaced_and_gone() -> None:
    # a second reboundx.Extras(sim) drops the first (and with it every state of it)
    sim = _ring(2)
    hill = ringplug.attach(sim, SATURN, "ias15")
    g = ringplug.add_self_gravity(sim, "basic")
    with pytest.raises(ValueError, match="a second Extras would replace them"):
        reboundx.Extras(sim)                        # refused (test_reboundx) ...
    replace_extras_unchecked(sim)                   # ... unless bypassed
    gc.collect()
    with pytest.raises(StaleHandleError):
        g.refreshes                                 # noqa: B018
    with pytest.raises(StaleHandleError):
        hill.frequencies                            # noqa: B018
