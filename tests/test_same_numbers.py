"""The restructuring (issue 9) changed no number: a shipped config's row against values computed before it.

The values below were written by `hopsweep run configs/thesis-design.yaml` at commit 8a4398d (before the
engine contract, the explicit JAX set-up and the layering moved code around). The tolerance is 1e-12
relative: float64 round-off only (a sum taken in another order), far below any physics tolerance.
They are the ideal servo's numbers (configs now default to `actuator_model: dc_motor`, issue 12), so the
config runs here with `actuator_model: ideal`: the old model must still give the old numbers.

They are also the three-tendon model's: MJX now steps vertical mode on the reduced model (the three
actuators as one, issue 15), so the test asks for the full one (`engine.REDUCED_VERTICAL = False`). The
reduced model gives the same row to 5.4e-12 relative (measured): its force is summed once instead of
three times, and energy_loss_per_hop_j, energy_margin_j and the servo's peak force are differences of
numbers 20-1000x larger, so that round-off shows above 1e-12 in them; tests/test_reduced_model.py holds
the reduced model to the full one step by step, and test_native / test_motor to native MuJoCo.

Likewise MJX's small Cholesky solves are now written out (mjx_model.small_linalg, issue 15) where LAPACK
did them, summing the same products in another order, so the test asks for LAPACK
(`engine.UNROLL_LINALG = False`). Measured with them written out (full model): 2.5e-12 in
energy_loss_per_hop_j, 3.2e-12 in energy_margin_j, 1.5e-12 in the peak force, at most 2.1e-13 in the
rest, and with the reduced model as well at most 9.4e-12; tests/test_small_linalg.py holds the written-
out solves to LAPACK's.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from mjx_model import engine
from sweep import config, runner

CONFIGS = Path(__file__).resolve().parent.parent / "configs"

BEFORE = {
    "n_hops": 7,
    "stance_time_s": 0.1430833333333391,
    "flight_time_s": 0.2656666666666844,
    "apex_first_m": 0.05811786249024739,
    "apex_last_m": 0.11005850900910101,
    "actuator_work_per_stance_j": 0.8985425074141801,
    "energy_loss_per_hop_j": 0.4765490410131236,
    "energy_margin_j": 0.42199346640105645,
    "peak_actuator_force_n": 136.02487611634822,
    "stroke_used_m": 0.005926655349194611,
    "status": "ok",
    "feasible": True,
}


@pytest.mark.parametrize("step", [0.0005, "auto"])
def test_thesis_design_row_is_unchanged(tmp_path, monkeypatch, step):
    # Under timestep_s: auto (issue 12) the design's ladder step is the old fixed 0.5 ms, so its row must
    # be the same to the same 1e-12 (one compiled function serves both). The pinned numbers are the ideal
    # servo's: the shipped config takes the default dc_motor, so the test names the old model.
    text = (CONFIGS / "thesis-design.yaml").read_text()
    assert config.parse(text).actuator_model == "dc_motor"  # the shipped config takes the default
    cfg = config.parse(text + "actuator_model: ideal\n", "thesis-design.yaml")
    cfg = cfg.model_copy(update={"timestep_s": step})
    monkeypatch.setattr(engine, "REDUCED_VERTICAL", False)
    monkeypatch.setattr(engine, "UNROLL_LINALG", False)
    out = runner.run(cfg, output=tmp_path / "run").output
    row = pd.read_parquet(out).iloc[0]
    for name, want in BEFORE.items():
        if isinstance(want, float):
            assert row[name] == pytest.approx(want, rel=1e-12), name
        else:
            assert row[name] == want, name
    assert row["timestep_s"] == 0.0005 and not row["timestep_too_coarse"]
