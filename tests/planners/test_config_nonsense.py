"""The planners' configs refuse nonsense at construction, in one line naming the field (issue f3:
``LatticeConfig(projection_window_m=(-1, -2))`` and the like were taken)."""

from __future__ import annotations

import numpy as np
import pytest

from planners.astar import AStarConfig
from planners.coverage import CoverageConfig
from planners.lattice import LatticeConfig
from planners.spiral import SpiralConfig

CONFIGS = [
    (lambda: LatticeConfig(projection_window_m=(-1, -2)), r"projection_window_m must be \(behind, ahead\), both >= 0"),
    (lambda: LatticeConfig(projection_window_m=(1.0,)), r"projection_window_m must be \(behind, ahead\)"),
    (lambda: LatticeConfig(margin_tolerance_m=-0.1), r"margin_tolerance_m must be >= 0"),
    (lambda: LatticeConfig(fallback_contact_slack_m=-1), r"fallback_contact_slack_m must be >= 0"),
    (lambda: LatticeConfig(return_clear_m=-3), r"return_clear_m must be >= 0 m or None"),
    (lambda: LatticeConfig(lane_width_m=0.0), r"lane_width_m must be > 0 m or None"),
    (lambda: LatticeConfig(offset_vehicle_width_m=-0.85), r"offset_vehicle_width_m must be > 0 m or None"),
    (lambda: LatticeConfig(min_prediction_speed_mps=0.0), r"min_prediction_speed_mps must be > 0"),
    (lambda: LatticeConfig(exact_static_check="no"), r"exact_static_check must be True or False, got 'no'"),
    (lambda: LatticeConfig(reference_fallback=None), r"reference_fallback must be True or False"),
    (lambda: LatticeConfig(geometry=None), r"LatticeConfig.geometry must be a VehicleGeometry, got NoneType"),
    (lambda: LatticeConfig(spiral={}), r"LatticeConfig.spiral must be a SpiralConfig, got dict"),
    (lambda: SpiralConfig(max_length_ratio=0.5), r"max_length_ratio must be >= 1"),
    (lambda: SpiralConfig(peak_samples=1), r"peak_samples must be >= 2"),
    (lambda: SpiralConfig(table_max_bearing_rad=0.0), r"table_max_bearing_rad must be in \(0, pi\]"),
    (lambda: SpiralConfig(table_max_heading_rad=7.0), r"table_max_heading_rad must be in \(0, pi\]"),
    (lambda: SpiralConfig(warm_start_radius_m=-0.05), r"warm_start_radius_m must be >= 0"),
    (lambda: SpiralConfig(warm_start_heading_rad=-1.0), r"warm_start_heading_rad must be >= 0"),
    (lambda: AStarConfig(dynamic_weight="yes"), r"AStarConfig.dynamic_weight must be True or False"),
    (lambda: AStarConfig(completeness_fallback=1), r"AStarConfig.completeness_fallback must be True or False"),
    (lambda: CoverageConfig(astar=None), r"CoverageConfig.astar must be an AStarConfig, got NoneType"),
]


@pytest.mark.parametrize("make, match", CONFIGS)
def test_configs_refuse_nonsense_at_construction(make, match):
    with pytest.raises(ValueError, match=match) as e:
        make()
    assert "\n" not in str(e.value)


def test_configs_keep_their_defaults_and_take_numpy_bools():
    LatticeConfig(), SpiralConfig(), AStarConfig(), CoverageConfig()
    cfg = LatticeConfig(exact_static_check=np.bool_(False), projection_window_m=(0.0, 4.0))
    assert cfg.exact_static_check is False
    assert AStarConfig(dynamic_weight=np.bool_(True)).dynamic_weight is True
