"""jaxcouette.system: one value for the physical system (no simulation here; the DSMC side of it —
Measurement.system, to_fit_data on real runs, one scene per model — is in tests/test_dsmc.py)."""
import json

import numpy as np
import pytest

import jaxcouette as jc
from jaxcouette import dsmc
from jaxcouette.models import canonical_model, model_from_dict, model_to_dict
from jaxcouette.system import System, Tracer


def z_law(alpha):  # module level: importable, so a CustomModel of it serialises by reference
    return 0.4 * (1.0 - alpha)


def test_equal_physics_is_one_value():
    a = System.of(alpha=0.5, model=jc.GK, mass_ratio=2.0)
    b = System.of(alpha=0.5, model="gk", mass_ratio=2.0, alpha12=0.5, size_ratio=1.0)
    c = System(alpha=0.5, model=jc.CollisionModel("label", 1.0), tracers=(Tracer(2.0),), scalar_tracer=True)
    assert a == b == c and hash(a) == hash(b) == hash(c) and a.model == "gk"
    assert canonical_model(jc.VISCOSITY) == canonical_model(jc.CollisionModel("v", 5.0 / 3.0)) == "viscosity"
    assert canonical_model(jc.CollisionModel("x", 1.2)) == jc.CollisionModel("x", 1.2)
    assert len({a, b, c}) == 1


def test_numpy_shape_rule_and_dialect():
    one = System.of(alpha=0.5, mass_ratio=2.0)
    two = System.of(alpha=0.5, mass_ratio=(2.0, 0.5), size_ratio=[1.0, 2.0], alpha12=0.7)
    assert one.scalar_tracer and one.mass_ratio == 2.0 and one.alpha12 == 0.5
    assert not two.scalar_tracer and two.mass_ratio == (2.0, 0.5) and two.size_ratio == (1.0, 2.0)
    assert two.alpha12 == (0.7, 0.7) and two.n_tracers == 2
    assert System.of(alpha=0.5).tracers == () and System.of(alpha=0.5).mass_ratio is None
    kw = two.kwargs()
    assert kw == dict(alpha=0.5, model="gk", mass_ratio=(2.0, 0.5), size_ratio=(1.0, 2.0), alpha12=(0.7, 0.7))
    assert System.of(**kw) == two and System.of(**one.kwargs()) == one
    assert System.of(z=0.3).z_value == 0.3 and System.of(alpha=0.5, model="viscosity").z_value == pytest.approx(5 / 12)
    # the DSMC dialect: a System in place of the keywords gives the same scene and params
    sc1, p1 = dsmc.couette(system=two, wall_speed=4.0, length=8.0, particles=400, cells=10)
    sc2, p2 = dsmc.couette(wall_speed=4.0, length=8.0, particles=400, cells=10, **kw)
    assert sc1 == sc2 and all(np.array_equal(x, y) for x, y in zip(p1, p2))
    assert dsmc.couette(system=one, wall_speed=4.0, length=8.0, particles=400)[0].scalar_tracer
    from jaxcouette.dsmc.params import systems_of

    assert systems_of(sc1, p1) == (two,)
    # the package's one rule: a keyword beside the system must equal its value (then it is fine)
    with pytest.raises(ValueError, match=r"alpha = 0.6 contradicts the system's alpha = 0.5"):
        dsmc.couette(system=two, alpha=0.6, wall_speed=4.0, length=8.0, particles=400)
    with pytest.raises(ValueError, match=r"model = 'viscosity' contradicts the system's model = 'gk'"):
        dsmc.couette(system=two, model="viscosity", wall_speed=4.0, length=8.0, particles=400)
    sc3, p3 = dsmc.couette(system=two, alpha=0.5, model="gk", mass_ratio=(2.0, 0.5), size_ratio=[1.0, 2.0],
                           wall_speed=4.0, length=8.0, particles=400, cells=10)
    assert sc3 == sc1 and all(np.array_equal(x, y) for x, y in zip(p3, p1))
    with pytest.raises(ValueError, match="gives z = 0.3, not alpha"):
        dsmc.couette(system=System.of(z=0.3), wall_speed=4.0, length=8.0, particles=400)
    with pytest.raises(ValueError, match="alpha"):
        dsmc.couette(wall_speed=4.0, length=8.0, particles=400)


def test_select_tracer_and_differences():
    s = System.of(alpha=0.5, mass_ratio=(2.0, 0.5))
    assert s.select(0.5) == s.select(1) == System.of(alpha=0.5, mass_ratio=0.5)
    assert s.select(-1) == s.select(1) and s.tracer_index(2.0) == 0
    with pytest.raises(ValueError, match=r"tracer=3: the system's tracer mass ratios are \[2.0, 0.5\]"):
        s.select(3.0)
    with pytest.raises(ValueError, match="out of range"):
        s.select(2)
    with pytest.raises(ValueError, match="no tracer species"):
        System.of(alpha=0.5).select(0)
    other = System.of(alpha=0.6, model="viscosity", mass_ratio=(2.0, 0.4))
    d = s.differences(other)
    assert d[0].startswith("alpha (0.5 vs 0.6)") and d[1].startswith("model ('gk' vs 'viscosity')")
    assert any(x.startswith("tracers[1].mass_ratio (0.5 vs 0.4)") for x in d)
    assert s.differences(System.of(alpha=0.5, mass_ratio=(2.0, 0.5), alpha12=0.5)) == []
    assert s.gas() == System.of(alpha=0.5)


def test_lossless_serialisation_of_every_model_kind():
    custom = jc.CustomModel("mine", z_law)
    for model in ("gk", jc.VISCOSITY, jc.CollisionModel("rho", 1.3), custom):
        s = System.of(alpha=0.5, model=model, mass_ratio=(2.0, 0.5))
        back = System.from_dict(json.loads(json.dumps(s.to_dict())))
        assert back == s and hash(back) == hash(s)
        assert model_from_dict(model_to_dict(model)) == canonical_model(model)
    assert model_to_dict(custom)["z_of_alpha"] == f"{__name__}:z_law"
    with pytest.raises(ValueError, match="not importable"):
        System.of(alpha=0.5, model=jc.CustomModel("lam", lambda a: a)).to_dict()
    with pytest.raises(ValueError, match="cannot be imported"):
        model_from_dict({"kind": "CustomModel", "name": "gone", "z_of_alpha": "no_such_module:f"})


@pytest.mark.parametrize("kw, name", [
    (dict(), "exactly one of alpha"),
    (dict(alpha=0.5, z=0.2), "exactly one of alpha"),
    (dict(alpha=1.5), "alpha"),
    (dict(alpha=0.5, mass_ratio=-1.0), "mass_ratio"),
    (dict(alpha=0.5, mass_ratio=2.0, size_ratio=0.0), "size_ratio"),
    (dict(alpha=0.5, mass_ratio=2.0, alpha12=1.2), "alpha12"),
    (dict(alpha=0.5, mass_ratio=(2.0, 0.5), size_ratio=(1.0, 2.0, 3.0)), "size_ratio"),
    (dict(alpha=0.5, mass_ratio=[[2.0]]), "mass_ratio"),
    (dict(alpha=0.5, model="hard"), "model"),
])
def test_bad_input_names_the_parameter(kw, name):
    with pytest.raises(ValueError, match=name):
        System.of(**kw)


@pytest.mark.slow
def test_theory_has_the_measurement_shapes():
    """System.theory: scalar tracer -> impurity fields of a's shape; several -> a.shape + (T,),
    each column the single-tracer theory."""
    a = np.array([0.9, 1.2])
    g, one = System.of(alpha=0.5, mass_ratio=2.0).theory(a)
    _, two = System.of(alpha=0.5, mass_ratio=(2.0, 0.5)).theory(a)
    assert g.gamma.shape == (2,) and one.chi.shape == (2,) and two.chi.shape == (2, 2)
    np.testing.assert_allclose(two.chi[:, 0], one.chi, rtol=1e-13)
