"""The detector's zone rules, case by case against the rules as documented (Sec. V)."""

from __future__ import annotations

import pytest

from dmfftc.detector import FaultDetector
from dmfftc.detector_zones import DEGRADED, HEALTHY, LOCKED, UNSURE, window_zone, zone
from dmfftc.observer import JointStateObserver

#: lock < lock_release < degrade < recover
TH = (0.2, 0.35, 0.6, 0.9)


@pytest.mark.parametrize(
    ("state", "s", "expected"),
    [
        (HEALTHY, 0.1, LOCKED),  # below lock
        (HEALTHY, 0.3, DEGRADED),  # below degrade
        (HEALTHY, 0.7, HEALTHY),
        (DEGRADED, 0.1, LOCKED),
        (DEGRADED, 0.7, DEGRADED),  # a degraded joint recovers at recover only
        (DEGRADED, 0.95, HEALTHY),
        (LOCKED, 0.3, LOCKED),  # the release's hysteresis: locked below lock_release
        (LOCKED, 0.4, DEGRADED),
        (LOCKED, 0.7, DEGRADED),
        (LOCKED, 0.95, HEALTHY),
    ],
)
def test_zone(state: int, s: float, expected: int) -> None:
    assert zone(state, s, *TH) == expected


@pytest.mark.parametrize(
    ("state", "q", "expected"),
    [
        (HEALTHY, 0.05, LOCKED),  # the whole window [-0.05, 0.15] below lock
        (LOCKED, 1.0, HEALTHY),  # the whole window [0.9, 1.1] at or above recover
        (LOCKED, 0.2, LOCKED),  # [0.1, 0.3]: below the release
        (LOCKED, 0.25, UNSURE),  # [0.15, 0.35]: straddles the release
        (LOCKED, 0.45, DEGRADED),  # [0.35, 0.55]
        (LOCKED, 0.5, UNSURE),  # [0.4, 0.6]: reaches degrade
        (DEGRADED, 0.5, DEGRADED),  # [0.4, 0.6] within [lock, recover)
        (DEGRADED, 0.25, UNSURE),  # [0.15, 0.35] straddles lock
        (HEALTHY, 0.75, HEALTHY),  # [0.65, 0.85] above degrade
        (HEALTHY, 0.4, DEGRADED),  # [0.3, 0.5]
        (HEALTHY, 0.6, UNSURE),  # [0.5, 0.7] straddles degrade
    ],
)
def test_window_zone(state: int, q: float, expected: int) -> None:
    assert window_zone(state, q, 0.05, 2.0, *TH) == expected  # q ± 2·0.05


def test_the_detector_reads_its_own_thresholds_and_an_unsure_window_is_none() -> None:
    det = FaultDetector(
        JointStateObserver(3, 1e-3), lock_level=TH[0], lock_release=TH[1],
        degrade_level=TH[2], recover_level=TH[3], confidence=2.0,
    )  # fmt: skip
    assert det._zone(LOCKED, 0.3) == LOCKED and det._zone(LOCKED, 0.4) == DEGRADED
    assert det._window_zone(HEALTHY, 0.6, 0.05) is None
    assert det._window_zone(HEALTHY, 0.4, 0.05) == DEGRADED
