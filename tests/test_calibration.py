"""The rig's identifiable parameters live in the MJCF: applying them to a spec and reading
them back round-trips, and moving the CG keeps the inertia about the pivot."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from quad3dof.twin import calibration, model
from quad3dof.core.errors import InputError


def _pivot_inertia(spec) -> np.ndarray:
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    rig = model.rig_from_model(m, "x", model.AXES)
    return full[np.ix_(rig.dof_adr, rig.dof_adr)]


def test_parameters_round_trip_through_the_spec_and_keep_the_pivot_inertia():
    spec = model.load_spec()
    base = calibration.RigParameters.of_spec(spec)
    assert base.thrust_exponent == 2.0 and base.cg_m == pytest.approx((0.0, 0.0, -0.02))
    before = _pivot_inertia(spec)
    new = dataclasses.replace(base, thrust_gain=(0.66, 0.54, 0.89, 0.73), thrust_exponent=2.8,
                              yaw_drag_arm_m=(0.05, 0.056), cg_m=(0.0053, 0.0019, -0.0096), pitch_ring_cg_z_m=0.0,
                              friction_nm=(0.022, 0.0, 0.02), damping_nms=(0.052, 0.06, 0.28), motor_tau_s=0.05,
                              stops_deg=((-35.0, 42.0), (-55.0, 44.0)))
    new.apply(spec)
    back = calibration.RigParameters.of_spec(spec)
    for f in dataclasses.fields(new):
        assert np.allclose(np.asarray(getattr(back, f.name), dtype=float),
                           np.asarray(getattr(new, f.name), dtype=float), rtol=1e-12, atol=1e-12), f.name
    # the CG moved by millimetres, the frame's inertia about the pivot stayed (parallel axes)
    np.testing.assert_allclose(_pivot_inertia(spec), before, rtol=1e-9, atol=1e-12)
    rig = model.rig_from_model(spec.compile(), "x", model.AXES)
    assert rig.rotors.thrust_exponent == 2.8 and rig.rotors.thrust_at_ref_n == pytest.approx((0.66, 0.54, 0.89, 0.73))
    assert rig.rotors.drag_arm_m == pytest.approx((0.05, -0.056, 0.05, -0.056))


def test_bad_parameters_name_the_field():
    base = calibration.RigParameters.of_spec(model.load_spec())
    with pytest.raises(InputError, match="thrust_exponent"):
        dataclasses.replace(base, thrust_exponent=-1.0)
    with pytest.raises(InputError, match="stops_deg"):
        dataclasses.replace(base, stops_deg=((10.0, 40.0), (-50.0, 40.0)))
