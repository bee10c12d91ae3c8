"""A new user's trial of the planners as a library: the checks at construction. A perceived object
of negative or non-finite size, a perception entry without its position, nonsense vehicle geometry,
tracker, bench and speed configs, a bench run at a speed of 0 or NaN or from a heading "east": each
is refused with a message naming the field and its value; a perceived object of size 0 is a point
the speed limit sees. (The stack's side of the same trial: test_stack_inputs.py.)"""

from __future__ import annotations

import math

import numpy as np
import pytest

from planners.types import PerceivedObject, VehicleGeometry


# ----------------------------------------------------------------------- perceived objects
@pytest.mark.parametrize(("length", "width", "field"), [(-1.0, -1.0, "length_m"), (1.0, -1.0, "width_m"),
                                                          (math.nan, 1.0, "length_m"), (1.0, math.inf, "width_m")])
def test_a_negative_or_non_finite_size_is_refused_by_name(length, width, field):
    with pytest.raises(ValueError, match=rf"invalid PerceivedObject: .*\b{field}="):
        PerceivedObject(x_m=2.0, y_m=3.5, length_m=length, width_m=width, kind="agv")
    with pytest.raises(ValueError, match=rf"\b{field}=.*perception entry"):
        PerceivedObject.from_dict({"x_m": 2.0, "y_m": 3.5, "length_m": length, "width_m": width})


@pytest.mark.parametrize("kwargs", [{"radius_m": -0.3}, {"radius_m": math.nan}, {"x_m": math.nan},
                                    {"vx_mps": math.inf}, {"heading_rad": "east"}, {"track_id": True},
                                    {"y_m": True}])
def test_other_bad_fields_are_refused_by_name(kwargs):
    name = next(iter(kwargs))
    with pytest.raises(ValueError, match=rf"\b{name}="):
        PerceivedObject(**{"x_m": 2.0, "y_m": 3.5, **kwargs})


def test_a_perception_entry_without_its_position_names_the_key_and_the_entry():
    with pytest.raises(KeyError, match=r"perception entry \{'y_m': 3.5, 'kind': 'agv'\} has no 'x_m'"):
        PerceivedObject.from_dict({"y_m": 3.5, "kind": "agv"})
    with pytest.raises(KeyError, match="has no 'x_m' or 'y_m'"):
        PerceivedObject.from_dict({"kind": "agv"})
    with pytest.raises(ValueError, match=r"x_m='two' is not a number \(perception entry"):
        PerceivedObject.from_dict({"x_m": "two", "y_m": 3.5})
    with pytest.raises(TypeError, match="a perception entry must be a dict"):
        PerceivedObject.from_dict((2.0, 3.5))


def test_a_point_object_meets_the_corridor():
    """A size of 0 is a point: its circles used to have radius 0, which meet no corridor (excess < 0
    never holds), so the speed limit never saw it."""
    from planners.speed import SpeedLimiter, longitudinal_gaps
    from planners.tracking_sim import straight_path
    from planners.types import CartState

    path = straight_path(10.0)
    veh = VehicleGeometry()
    for point in (PerceivedObject(x_m=5.0, y_m=0.0, length_m=0.0, width_m=0.0, kind="agv"),
                  PerceivedObject(x_m=5.0, y_m=0.0, radius_m=0.0)):
        gaps = longitudinal_gaps(path, [point], veh)
        assert gaps.gap_m[0] == pytest.approx(5.0 - veh.front_from_rear_axle_m, abs=0.01)
        # (the path from the rear axle) 2 m ahead of the bumper: the cautious speed; 1.2 m (within the stop
        # margin and its buffer): stop
        lim = SpeedLimiter(geometry=veh).limit(CartState(2.0, 0.0, 0.0, 1.1), straight_path(8.0, x0_m=2.0), [point])
        assert lim.reason.value == "slow" and lim.object_index == 0
        lim = SpeedLimiter(geometry=veh).limit(CartState(2.8, 0.0, 0.0, 0.0), straight_path(7.0, x0_m=2.8), [point])
        assert lim.reason.value == "stop" and lim.limit_mps == 0.0
    thin = PerceivedObject(x_m=5.0, y_m=0.0, length_m=2.0, width_m=0.0, heading_rad=math.pi / 2, kind="clutter")
    assert longitudinal_gaps(path, [thin], veh).gap_m[0] == pytest.approx(5.0 - veh.front_from_rear_axle_m, abs=0.01)


# ----------------------------------------------------------------------- vehicle geometry and configs
@pytest.mark.parametrize(("kwargs", "field"), [
    ({"max_steer_rad": math.radians(100.0)}, "max_steer_rad"),
    ({"max_steer_rad": math.radians(90.0)}, "max_steer_rad"),
    ({"max_steer_rad": 0.0}, "max_steer_rad"),
    ({"emergency_brake_mps2": -5.0}, "emergency_brake_mps2"),
    ({"service_brake_mps2": 0.0}, "service_brake_mps2"),
    ({"max_steer_rate_radps": -1.0}, "max_steer_rate_radps"),
    ({"max_accel_mps2": 0.0}, "max_accel_mps2"),
    ({"rear_overhang_m": -0.1}, "rear_overhang_m"),
    ({"width_m": math.inf}, "width_m"),
    ({"length_m": True}, "length_m"),
])
def test_vehicle_geometry_refuses_nonsense_by_name(kwargs, field):
    with pytest.raises(ValueError, match=rf"invalid VehicleGeometry: {field}="):
        VehicleGeometry(**kwargs)


def test_vehicle_geometry_takes_numpy_scalars_as_numbers():
    v = VehicleGeometry(max_steer_rad=np.float32(math.radians(35.0)), max_accel_mps2=np.float64(0.5))
    assert type(v.max_steer_rad) is float and v.max_curvature_per_m == pytest.approx(0.886, abs=1e-3)
    assert VehicleGeometry(max_steer_rad=math.radians(89.0)).min_turn_radius_m > 0


@pytest.mark.parametrize(("make", "match"), [
    (lambda: __import__("planners.tracking_sim", fromlist=["SimConfig"]).SimConfig(max_time_s=-5.0),
     r"invalid SimConfig: max_time_s=-5.0 must be > 0"),
    (lambda: __import__("planners.tracking_sim", fromlist=["SimConfig"]).SimConfig(substeps=0),
     r"invalid SimConfig: substeps=0 must be a whole number >= 1"),
    (lambda: __import__("planners.control", fromlist=["x"]).PurePursuitConfig(curvature_feedforward="no"),
     r"curvature_feedforward='no' must be True or False"),
    (lambda: __import__("planners.control", fromlist=["x"]).StanleyConfig(softening_mps=0.0),
     r"invalid StanleyConfig: softening_mps=0.0 must be > 0"),
    (lambda: __import__("planners.control", fromlist=["x"]).MPCConfig(horizon_steps=1),
     r"invalid MPCConfig: horizon_steps=1 must be a whole number >= 2"),
    (lambda: __import__("planners.control", fromlist=["x"]).MPCConfig(check_termination_iters=0),
     r"invalid MPCConfig: check_termination_iters=0 must be a whole number >= 1"),
    (lambda: __import__("planners.speed", fromlist=["x"]).SpeedConfig(cautious_speed_mps=2.0),
     r"invalid SpeedConfig: cautious_speed_mps=2.0 must not exceed cruise_speed_mps=1.1"),
])
def test_the_other_configs_name_the_field_and_the_value(make, match):
    with pytest.raises(ValueError, match=match):
        make()


# ----------------------------------------------------------------------- the tracking bench
@pytest.mark.parametrize("speed", [0.0, -1.0, math.nan, math.inf, "1.0", True])
def test_simulate_refuses_a_speed_that_is_not_positive_and_finite(speed):
    """The trial: speed 0 ran 200,101 steps (its time limit 2 L / 1e-3 + 10 s), NaN failed with "cannot
    convert float NaN to integer"."""
    from planners.control import make_tracker
    from planners.tracking_sim import simulate, straight_path
    from planners.types import CartState

    with pytest.raises(ValueError, match=r"simulate: speed_mps=.* must be a finite speed > 0"):
        simulate(make_tracker("pure_pursuit"), straight_path(5.0), CartState(0.0, 0.0, 0.0, 1.0), speed)


def test_simulate_checks_a_speed_profile_and_the_start():
    from planners.control import make_tracker
    from planners.tracking_sim import simulate, straight_path
    from planners.types import CartState

    pp, path, start = make_tracker("pure_pursuit"), straight_path(5.0), CartState(0.0, 0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match=r"speed_mps at the start .* must be > 0"):
        simulate(pp, path, start, lambda s: 0.0)
    with pytest.raises(ValueError, match=r"speed_mps\(2\.\d\d\) gave nan"):
        simulate(pp, path, start, lambda s: 1.0 if s < 2.0 else math.nan)
    with pytest.raises(ValueError, match=r"start\.heading_rad='east'"):
        simulate(pp, path, CartState(0.0, 0.0, "east", 1.0), 1.0)
    assert simulate(pp, path, start, lambda s: np.float64(1.0)).reached_end


def test_numbers_of_other_types_are_numbers_too():
    """The checks' fast path takes Python floats; ints and numpy scalars go the long way and are taken."""
    o = PerceivedObject(x_m=2, y_m=np.float32(3.5), length_m=1, width_m=np.int64(0), track_id=np.int64(3),
                        radius_m=np.float64(0.3))
    assert o.bounding_radius_m == pytest.approx(0.3)
    d = PerceivedObject.from_dict({"x_m": np.float32(2.0), "y_m": 3, "track_id": np.int64(4), "kind": "agv"})
    assert (d.x_m, d.y_m, d.track_id) == (2.0, 3.0, 4) and type(d.x_m) is float
    with pytest.raises(ValueError, match=r"track_id=1.5 is not a whole number|track_id"):
        PerceivedObject(x_m=1.0, y_m=1.0, track_id=1.5)
