"""Shared pieces of the laws (controllers/law.py)."""
from __future__ import annotations

from pathfollow.controllers.law import Episodes


def test_episodes_log_first_then_powers_of_ten():
    episodes = Episodes()
    logged = []
    for k in range(1, 1001):  # 1000 episodes of two limited evaluations each
        logged.append(episodes.update(True))
        assert not episodes.update(True)  # the same episode goes on
        assert not episodes.update(False)
    assert [k + 1 for k, hit in enumerate(logged) if hit] == [1, 10, 100, 1000]
    assert episodes.totals() == "episode 1000, 2000 evaluations so far"
