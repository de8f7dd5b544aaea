"""The relaxed passes after the starts (``methods/nlp/relax.py``): at eps = 0 the passes at twice the limit, then at
three times it; with a tracking tolerance the passes at twice the limit only, sharing the first pass's relaxed point."""
from __future__ import annotations

from pathlib import Path

import pytest

import uav_isac_ros.methods.nlp.relax as relax_module
from uav_isac_ros.planner import plan
from uav_isac_ros.scenario import load_scenario

PAPER = Path(__file__).resolve().parents[3] / "config" / "paper.yaml"


@pytest.fixture(scope="module")
def paper_xi2p5():
    # one process: the relaxed passes run here, where the test sees them (with workers 2 a pool process may run them)
    return load_scenario(PAPER).with_updates(crb_max_m2=2.5, workers=1)


def _stages(monkeypatch) -> list:
    """Record the schedule of every relaxed pass's continuation stage."""
    stages: list = []
    real = relax_module.continuation

    def counted(*args, **kwargs):
        stages.append((args[3], tuple(kwargs["schedule"])))
        return real(*args, **kwargs)

    monkeypatch.setattr(relax_module, "continuation", counted)
    return stages


def test_at_eps_0_the_wider_passes_follow_the_passes_at_twice_the_limit(monkeypatch, paper_xi2p5):
    stages = _stages(monkeypatch)
    res = plan(paper_xi2p5)
    assert res.feasible
    schedules = [s for _, s in stages]
    assert schedules[0] == relax_module.RELAX and relax_module.WIDER_RELAX in schedules
    first_wider = schedules.index(relax_module.WIDER_RELAX)
    assert set(schedules[:first_wider]) == {relax_module.RELAX} and set(schedules[first_wider:]) == {relax_module.WIDER_RELAX}
    assert all(label == "relaxed best" for label, _ in stages)
    # the wider passes keep a plan only when it is better: never below the plan without them
    monkeypatch.setattr(relax_module, "WIDER_RELAX", ())
    without = plan(paper_xi2p5)
    assert res.min_throughput_bits_per_hz >= without.min_throughput_bits_per_hz


def test_the_robust_relaxed_passes_share_the_first_passs_relaxed_point(monkeypatch, paper_xi2p5):
    """With a tracking tolerance: passes at twice the limit only, and after the first from the first's relaxed point
    (one continuation stage; every pass starts from the same point and its one check: the paper's 2 m plan makes
    two passes)."""
    stages = _stages(monkeypatch)
    res = plan(paper_xi2p5.with_updates(tracking_tolerance_m=2.0))
    starts = [r for r in res.iterations if r.note.startswith("relaxed best: start")]
    assert res.feasible and stages == [("relaxed best", relax_module.RELAX)] and len(starts) == 2
    assert starts[0].max_crb_m2 == starts[1].max_crb_m2  # the same point, the same check


def test_an_exchange_converged_only_where_ipopt_came_back_to_the_accepted_value():
    """``exchange._returned``: the rule that lets ``crb_slack`` skip the other starts (a solution below the accepted
    iterate's value by more than the tolerance says nothing of the accepted iterate)."""
    from uav_isac_ros.methods.nlp.exchange import _returned

    assert _returned(100.0, 100.0, 1e-4) and _returned(99.995, 100.0, 1e-4) and _returned(100.5, 100.0, 1e-4)
    assert not _returned(99.98, 100.0, 1e-4) and not _returned(98.97, 99.89, 1e-4)
