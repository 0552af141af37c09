import numpy as np

from safe_hri_env.envs.task import PickPlaceTask, min_jerk


def test_min_jerk_boundary_conditions():
    p0, p1 = np.zeros(3), np.array([0.3, -0.2, 0.1])
    x, xd, xdd = min_jerk(p0, p1, 1.2, 0.0)
    np.testing.assert_allclose(x, p0)
    np.testing.assert_allclose(xd, 0)
    np.testing.assert_allclose(xdd, 0)
    x, xd, xdd = min_jerk(p0, p1, 1.2, 1.2)
    np.testing.assert_allclose(x, p1)
    np.testing.assert_allclose(xd, 0, atol=1e-12)
    # velocity is the derivative of position
    h = 1e-6
    fd = (min_jerk(p0, p1, 1.2, 0.5 + h)[0] - min_jerk(p0, p1, 1.2, 0.5 - h)[0]) / (2 * h)
    np.testing.assert_allclose(min_jerk(p0, p1, 1.2, 0.5)[1], fd, rtol=1e-6)


def test_next_segment_waits_for_the_end_effector():
    task = PickPlaceTask()
    start_end = task.end.copy()
    far = task.end + np.array([0.0, 0.0, 0.05])
    for _ in range(int(3.0 / 0.01)):
        task.update(far, 0.01)
    assert task.segment == 0, "segment advanced although the end effector never arrived"
    np.testing.assert_allclose(task.reference()[0], start_end)
    task.update(start_end, 0.01)
    assert task.segment == 1


def test_cycle_releases_after_three_segments():
    task = PickPlaceTask()
    events = []
    for _ in range(2000):
        events.append(task.update(task.reference()[0], 0.01))
        if "release" in events:
            break
    assert events.count("release") == 1 and task.placements == 1
