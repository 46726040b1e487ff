"""The textbook (Kurdila & Ben-Tzvi, Dynamics and Control of Robotic Systems, ch. 7), in its own
frame: the camera at the origin, four points at (+-4, +-4, 8), f = 1 on an unbounded image
plane, the continuous-time law with gain 1, the camera turned about its optical axis.

Table 7.1's maximum range, as printed: pi/4 8.8, pi/2 11.5, 3pi/4 22, 7pi/8 45, 99pi/100 600.
The book does not say how it integrated; its figures lie 1.6 % (pi/4) to 18 % (99pi/100) above
the exact continuous-time solution, in which the image square shrinks by cos(psi / 2) halfway
and the depth peaks at 8 / cos(psi / 2) (derived; our runs meet it to 1e-4). So the book's
figures are held to 20 %, and the order they rise in exactly."""

import math

import pytest

from peer_helpers import book_geometry, run_free_camera

BOOK_TABLE_7_1 = {math.pi / 4: 8.8, math.pi / 2: 11.5, 3 * math.pi / 4: 22.0,
                  7 * math.pi / 8: 45.0, 0.99 * math.pi: 600.0}

@pytest.mark.slow
def test_table_7_1_retreat_in_the_books_own_frame():
    ranges = {}
    for psi, book in BOOK_TABLE_7_1.items():
        metrics = run_free_camera(book_geometry(psi, 0.0)).metrics
        assert metrics["status"] == "converged"
        ranges[psi] = metrics["max_depth"]
        assert ranges[psi] == pytest.approx(8.0 / math.cos(psi / 2), rel=1e-4)
        assert ranges[psi] == pytest.approx(book, rel=0.2)
    assert list(ranges.values()) == sorted(ranges.values())


@pytest.mark.slow
@pytest.mark.parametrize("law", ["pbvs", "2.5d"])
def test_pose_laws_do_not_retreat_on_the_books_geometry(law):
    """Near pi, where the book's IBVS retreats to 600, the pose-based laws keep the camera at
    the target's depth (their rotation is decoupled from the translation)."""
    metrics = run_free_camera(book_geometry(0.99 * math.pi, 0.0), {
        "controller.law": law, "controller.period": 0.01, "controller.tolerance": 1e-6}).metrics
    assert metrics["status"] == "converged"
    assert metrics["max_depth"] == pytest.approx(8.0, abs=1e-6)  # to a micrometre
