"""Dry (Coulomb) friction of the planariser and the leg slide, thesis (3.9)-(3.30) (issue 12)."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from mjx_model import engine, native, params
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.engine import model_indices
from mjx_model.params import Design
from mjx_model.thesis import engine as thesis

DT_S = 0.0005
LEAN = dict(actuator_mass_kg=0.0, leg_mass_kg=0.0, foot_mass_kg=0.3, drop_height_m=0.05)
"""The thesis's M = 5.1 kg on the spring, a 0.3 kg foot, no leg damping: a friction-only drop."""
CASES = {"planariser": (5.0, 0.0), "leg": (0.0, 5.0), "both": (5.0, 5.0)}


@functools.cache
def _drop(pf: float, lf: float, duration_s: float = 1.2):
    """A passive drop on the native engine, with each step's mean velocity and hop number (cached: the
    native engine reads the friction rows from each step's MjData, about 4 ms a step)."""
    d = Design.stack([Design(planariser_friction_n=pf, leg_friction_n=lf, **LEAN)])
    steps = []
    res = native.simulate(
        d,
        Controller("none"),
        EngineOptions(duration_s=duration_s, timestep_s=DT_S),
        on_step=lambda f, hs: steps.append((f["qvel"][0].copy(), int(hs.n_touchdowns[0]))),
    )
    v1 = np.array([v for v, _ in steps])
    vm = 0.5 * (np.vstack([np.zeros(v1.shape[1]), v1[:-1]]) + v1)  # the step's mean velocity, as the books
    return d, res, vm, np.array([h for _, h in steps])


@pytest.mark.parametrize("case", sorted(CASES))
def test_friction_loss_per_hop_is_the_force_times_the_distance_slid(case):
    pf, lf = CASES[case]
    d, res, vm, hop = _drop(pf, lf)
    st = model_indices("vertical", DT_S)
    slid = np.abs(vm) * DT_S
    loss = res.hops["friction_j"][0]
    n = int(np.isfinite(loss).sum())
    assert n >= 2
    for h in range(n):
        bound = pf * slid[hop == h + 1, st.base_z_dof].sum() + lf * slid[hop == h + 1, st.spring_dof].sum()
        # Never more than F x distance (|f| <= F on every row, every step); at least 93% of it: MuJoCo's
        # friction rows are soft (their default solimp 0.9), so where the slide nearly stops (the body's
        # turn at the bottom, the foot settling on its stop) the row pushes less than F. Measured 95-98%.
        assert loss[h] <= bound * (1 + 1e-9)
        assert loss[h] >= 0.93 * bound, (h, loss[h], bound)
    # Coulomb, not viscous: every hop loses energy, so the apex falls hop by hop.
    apex = res.hops["apex_m"][0][np.isfinite(res.hops["apex_m"][0])]
    assert np.all(np.diff(np.concatenate([[d.drop_height_m[0]], apex])) < 0)


def test_books_close_with_friction():
    # The 2% of each hop's energy, with both frictions: measured 0.12% and 0.74% (the second hop
    # is a 5 mm one). Before the touchdown step's own work was taken out of the residual (metrics.hop_table)
    # it read 5% and 18%: a decaying hop's two touchdown impacts differ, and each hop counted one of them.
    d, res, _, _ = _drop(5.0, 5.0)
    apex = res.hops["apex_m"][0]
    ok = np.isfinite(res.hops["residual_j"][0])
    assert ok.sum() >= 2
    hop_energy = params.total_mass_kg(d)[0] * params.GRAVITY_M_PER_S2 * apex[ok]
    assert np.all(np.abs(res.hops["residual_j"][0][ok]) < 0.02 * hop_energy)
    assert np.all(res.hops["friction_j"][0][ok] > 0)


def test_native_engine_takes_friction_rows_and_refuses_others():
    # The structure check knows the friction rows of the two slides; frictionloss on any other dof
    # would be missed by the qfrc_constraint split, so it is still refused.
    from mjx_model import variants

    m = variants.native_models(
        Design.stack([Design(leg_friction_n=2.0, planariser_friction_n=1.0)]), "vertical", DT_S
    )[0]
    st = model_indices("vertical", DT_S)
    native._check_structure(m, st.spring_jnt, st.axial_jnt)
    m.dof_frictionloss[st.axial_dof] = 1.0
    with pytest.raises(RuntimeError, match="friction loss on dofs other than"):
        native._check_structure(m, st.spring_jnt, st.axial_jnt)


def test_planariser_friction_is_refused_in_3d():
    from mjx_model.mjcf import build_xml

    with pytest.raises(ValueError, match="planariser_friction_n"):
        build_xml(Design(planariser_friction_n=1.0), "3d")


@pytest.mark.slow
def test_mjx_native_and_thesis_engines_agree_with_friction():
    # Both frictions on (one MJX compile); the first hop: stance, apex and its friction loss.
    d = Design.stack([Design(planariser_friction_n=5.0, leg_friction_n=5.0, **LEAN)])
    opts = EngineOptions(duration_s=0.6, timestep_s=DT_S)
    runs = {
        name: sim(d, Controller("none"), opts)
        for name, sim in (("mjx", engine.simulate), ("native", native.simulate), ("thesis", thesis.simulate))
    }
    ref = runs["native"]
    for name, tol in (("mjx", 0.01), ("thesis", 0.05)):
        # MJX 1%: its two Newton iterations against MuJoCo C's on the non-smooth friction rows (measured
        # 0.35% on the apex, 0.1% on the loss). Thesis 5%: its Coulomb is exact (implicit, no creep)
        # where MuJoCo's rows are soft, so it loses 2% more on the first hop, which leaves an apex 4.6%
        # lower; its contact model differs too (the existing 1-2.5%).
        r = runs[name]
        assert r.metrics["status"][0] == 0
        for key in ("stance_s", "apex_m", "friction_j"):
            assert r.hops[key][0, 0] == pytest.approx(ref.hops[key][0, 0], rel=tol), (name, key)
