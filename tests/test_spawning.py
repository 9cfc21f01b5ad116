"""Seeded spawns: the resting poses a spawn samples from are computed once and shared read-only."""

import numpy as np
import pytest

from bimanual.station.models import OBJECTS
from bimanual.station.spawning import resting_poses


@pytest.mark.parametrize("graspable", [True, False])
def test_resting_poses_are_computed_once_and_equal_a_fresh_computation(graspable):
    for name in OBJECTS:
        shared = resting_poses(name, graspable)
        assert resting_poses(name, graspable) is shared
        fresh = resting_poses.__wrapped__(name, graspable)
        assert len(fresh) == len(shared)
        for a, b in zip(shared, fresh):
            np.testing.assert_array_equal(a.R_WO.matrix(), b.R_WO.matrix())
            assert a.height == b.height
            np.testing.assert_array_equal(a.p_OC_W, b.p_OC_W)
            np.testing.assert_array_equal(a.size_W, b.size_W)


def test_shared_resting_poses_cannot_be_changed_in_place():
    pose = resting_poses("004_sugar_box")[0]
    with pytest.raises(ValueError, match="read-only"):
        pose.size_W[0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        pose.p_OC_W += 1.0


def test_inside_fixtures_is_the_per_fixture_overlap_test():
    from pydrake.math import RigidTransform, RollPitchYaw

    from bimanual.evaluation.tasks import inside_fixtures
    from bimanual.skills.grasping import boxes_overlap
    from bimanual.station.geometry import Box

    rng = np.random.default_rng(0)

    def box():
        return Box(RigidTransform(RollPitchYaw(rng.uniform(-np.pi, np.pi, 3)), rng.uniform(-0.2, 0.2, 3)),
                   rng.uniform(0.02, 0.2, 3))

    hits = 0
    for _ in range(300):
        obj, fixtures = box(), [box() for _ in range(int(rng.integers(0, 5)))]
        one_by_one = any(boxes_overlap(obj.X_WB.rotation().matrix(), obj.X_WB.translation(), 0.5 * obj.size,
                                       f.X_WB.rotation().matrix(), f.X_WB.translation(), 0.5 * f.size) for f in fixtures)
        assert inside_fixtures(obj, fixtures) == one_by_one
        hits += one_by_one
    assert 50 < hits < 250  # both answers are exercised
