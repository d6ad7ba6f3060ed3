"""Certification metrics (p99.73, failures, Clopper-Pearson bound) and tracks with sizes.

The bound is checked against closed forms (zero failures: ``1 - 0.1 ** (1 / n)``) and against
a brute-force inversion of the binomial tail; the quantile against numpy's.
"""

import json
import math
from dataclasses import dataclass, replace
from fractions import Fraction
from types import SimpleNamespace

import numpy as np
import pytest

from ascent_gym.envs.task.scenario_files import dumps_scenario
from ascent_gym.envs.task.scenarios import DEFAULT_SCENARIO, SCENARIOS
from ascent_gym.experiments import cli
from ascent_gym.experiments.evaluation.metrics import (
    CERTIFICATION_EPISODES,
    CERTIFICATION_RELIABILITY,
    TAIL_QUANTILE,
    TAIL_QUANTILE_MIN_EPISODES,
    certification,
    failure_rate_upper_bound,
    success,
    tail_quantile,
)
from ascent_gym.experiments.evaluation.protocol import evaluate, summarize_records
from ascent_gym.experiments.evaluation.results_files import (
    ResultsFileError,
    read_results,
    write_results,
)
from ascent_gym.experiments.evaluation.suite import Suite
from ascent_gym.experiments.reports import console, leaderboard

SMALL = Suite(episodes=12, seed=7)


def _binomial_cdf(k, n, p):
    """P(X <= k) for X ~ Binomial(n, p), summed exactly in rationals."""
    p = Fraction(p)
    return float(sum(math.comb(n, i) * p**i * (1 - p) ** (n - i) for i in range(k + 1)))


def _brute_force_upper(k, n, confidence=0.90):
    """The p at which P(X <= k) falls to 1 - confidence, by bisection (the CDF falls in p)."""
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _binomial_cdf(k, n, mid) > 1 - confidence:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


# --------------------------------------------------------------------------- the bound


def test_zero_failures_in_1705_certify_99_865_percent():
    bound = failure_rate_upper_bound(0, CERTIFICATION_EPISODES)
    assert bound == pytest.approx(1 - 0.1 ** (1 / 1705), rel=1e-12)
    assert round(100 * bound, 3) == 0.135
    assert bound <= 1 - CERTIFICATION_RELIABILITY
    # 1705 is the fewest episodes that do it (TP-2010-216447's sample size)
    assert failure_rate_upper_bound(0, CERTIFICATION_EPISODES - 1) > 1 - CERTIFICATION_RELIABILITY
    assert CERTIFICATION_EPISODES == math.ceil(math.log(0.1) / math.log(CERTIFICATION_RELIABILITY))


def test_zero_failures_in_230_bound_the_rate_at_one_percent():
    bound = failure_rate_upper_bound(0, 230)
    assert bound == pytest.approx(1 - 0.1 ** (1 / 230), rel=1e-12)
    assert round(100 * bound, 1) == 1.0


@pytest.mark.parametrize("k, n", [(0, 7), (1, 10), (3, 50), (5, 200), (17, 100), (9, 10)])
def test_the_bound_inverts_the_binomial_tail(k, n):
    bound = failure_rate_upper_bound(k, n)
    assert bound == pytest.approx(_brute_force_upper(k, n), rel=1e-9)
    assert _binomial_cdf(k, n, bound) == pytest.approx(0.10, rel=1e-9)
    assert k / n < bound < 1


def test_every_episode_failed_bounds_at_one_and_bad_counts_are_refused():
    assert failure_rate_upper_bound(200, 200) == 1.0
    assert failure_rate_upper_bound(1, 1) == 1.0
    for k, n in ((-1, 10), (11, 10), (0, 0), (1.0, 10), (True, 10)):
        with pytest.raises(ValueError, match=r"failures|episodes"):
            failure_rate_upper_bound(k, n)
    with pytest.raises(ValueError, match="confidence"):
        failure_rate_upper_bound(0, 10, confidence=1.0)


# --------------------------------------------------------------------------- the quantile


@pytest.mark.parametrize("n", [5, 200, 371, 1705])
def test_the_tail_quantile_is_numpy_s(n):
    x = np.random.default_rng(n).lognormal(size=n)
    assert tail_quantile(x) == np.percentile(x, 99.73)
    assert tail_quantile(x) == pytest.approx(np.quantile(x, TAIL_QUANTILE), rel=1e-14)
    assert tail_quantile(x, 50) == np.median(x)


def test_on_200_episodes_the_p99_73_lies_between_the_two_largest_errors():
    x = np.sort(np.random.default_rng(0).normal(size=200))
    q = tail_quantile(x)
    assert x[-2] <= q <= x[-1]
    h = TAIL_QUANTILE * 199
    assert q == pytest.approx(x[-2] + (h - 198) * (x[-1] - x[-2]))
    assert TAIL_QUANTILE_MIN_EPISODES == 371 == math.ceil(1 / (1 - TAIL_QUANTILE))


def test_the_tail_quantile_keeps_an_escape_s_infinite_error():
    x = np.r_[np.linspace(0.0, 1.0, 199), np.inf]
    assert tail_quantile(x) == np.inf
    with pytest.raises(ValueError, match="empty"):
        tail_quantile([])


# --------------------------------------------------------------------------- certification


def test_a_failure_is_an_episode_that_did_not_succeed_cutoff_or_not():
    records = [  # (termination, periapsis error, apoapsis error)
        ("cutoff", 0.1, -0.2),  # success
        ("cutoff", 1.5, 0.0),  # outside the tolerance
        ("propellant_exhausted", 0.0, 0.0),  # perfect orbit, but no cutoff
        ("cutoff", 0.0, 0.3),
    ]
    ok = [success(t, pe, ap) for t, pe, ap in records]
    errors = [math.sqrt(0.5 * (pe * pe + ap * ap)) for _, pe, ap in records]
    cert = certification(errors, ok)
    assert ok == [True, False, False, True]
    assert cert["failures"] == 2 and cert["episodes"] == 4 and cert["failure_rate"] == 0.5
    assert cert["failure_rate_upper90"] == failure_rate_upper_bound(2, 4)
    assert cert["insertion_error_p99_73_km"] == tail_quantile(errors)
    assert cert["tail_is_estimate"] is False
    assert certification([0.0] * 371, [True] * 371)["tail_is_estimate"] is True
    assert certification([0.0] * 370, [True] * 370)["tail_is_estimate"] is False
    with pytest.raises(ValueError, match="equal, non-empty"):
        certification([0.1], [])


# --------------------------------------------------------------------------- results files


@pytest.fixture(scope="module")
def mass_law():
    return evaluate("mass-law", SMALL)


def test_evaluate_prints_the_failures_and_their_bound(mass_law):
    text = console.summary_text(mass_law)
    k = mass_law.summary["certification"]["failures"]
    bound = 100 * failure_rate_upper_bound(k, 12)
    assert f"failures {k}/12 (90 % upper bound {bound:.3g} %)" in text
    assert "too few episodes for an estimate" in text


def test_the_summary_holds_the_certification_block(mass_law, tmp_path):
    doc = read_results(write_results(mass_law, tmp_path / "r.json"))
    block = doc["summary"]["certification"]
    errors = [e["insertion_error_km"] for e in doc["episodes"]]
    assert block == certification(errors, [e["success"] for e in doc["episodes"]])
    assert block == summarize_records(doc["episodes"])["certification"]
    assert block["episodes"] == 12 and block["tail_is_estimate"] is False


@pytest.mark.parametrize(
    "key, value, fragment",
    [
        ("failures", 3, "summary.certification.failures = 3 does not follow"),
        ("failure_rate_upper90", 0.5, "failure_rate_upper90 = 0.5 does not follow"),
        ("insertion_error_p99_73_km", 0.0, "insertion_error_p99_73_km = 0.0 does not follow"),
        ("tail_is_estimate", True, "tail_is_estimate = True does not follow"),
        ("failures", 1.5, "failures must be an integer"),
        ("failure_rate", 2.0, "failure_rate = 2 is outside [0, 1]"),
    ],
)
def test_a_forged_certification_block_is_refused(mass_law, tmp_path, key, value, fragment):
    path = write_results(mass_law, tmp_path / "r.json")
    doc = json.loads(path.read_text())
    doc["summary"]["certification"][key] = value
    path.write_text(json.dumps(doc))
    with pytest.raises(ResultsFileError, match="^" + str(path)) as err:
        read_results(path)
    assert fragment in str(err.value) and "\n" not in str(err.value)


@pytest.mark.slow
def test_an_older_file_without_the_block_loads_and_ranks_with_the_same_numbers(mass_law, tmp_path):
    new = write_results(mass_law, tmp_path / "new" / "r.json")
    doc = json.loads(new.read_text())
    del doc["summary"]["certification"]  # as written before the block existed
    old = tmp_path / "old" / "r.json"
    old.parent.mkdir()
    old.write_text(json.dumps(doc))
    (new_doc,), (old_doc,) = leaderboard.load([new]), leaderboard.load([old])
    assert "certification" not in old_doc["summary"]
    assert leaderboard.certification_of(old_doc) == new_doc["summary"]["certification"]
    assert leaderboard.render([old_doc]) == leaderboard.render([new_doc]).replace(
        str(new), str(old)
    )


# --------------------------------------------------------------------------- the leaderboard


def test_every_table_shows_p99_73_failures_and_the_bound(mass_law, tmp_path):
    docs = leaderboard.load([write_results(mass_law, tmp_path / "r.json")])
    table = leaderboard.render(docs)
    header = next(line for line in table.splitlines() if line.startswith("| rank"))
    cells = [c.strip() for c in header.split("|")[1:-1]]
    assert cells[cells.index("p95 (km)") + 1] == "p99.73 (km)"
    assert cells[cells.index("success") + 1 :][:2] == [
        "failures",
        "failure rate (90% upper bound)",
    ]
    row = next(line for line in table.splitlines() if "| mass-law |" in line)
    cert = docs[0]["summary"]["certification"]
    k = cert["failures"]
    assert f" {cert['insertion_error_p99_73_km']:.3f}* |" in row  # 12 episodes: marked
    assert f" {k} / 12 |" in row
    bound = 100 * failure_rate_upper_bound(k, 12)
    assert f"({bound:.3g} %)" in row
    assert "Clopper-Pearson" in table and "NASA/TP-2010-216447" in table


def test_a_certification_size_p99_73_is_not_marked():
    cert = certification(list(np.linspace(0, 1, 1705)), [True] * 1705)
    assert leaderboard._tail_cell(cert) == f"{cert['insertion_error_p99_73_km']:.3f}"
    assert leaderboard._failure_cells(cert) == ["0 / 1705", "0 % (0.135 %)"]


def test_the_nominal_tracks_keep_their_200_episodes_and_the_fault_tracks_certify():
    nominal = [t for t in leaderboard.TRACKS if not leaderboard.needs_certification(t.scenario)]
    assert [(t.scenario, t.episodes, t.seed) for t in nominal] == [
        ("falcon9-leo200", 200, 0),
        ("falcon9-iss", 200, 0),
    ]
    faults = [t for t in leaderboard.TRACKS if leaderboard.needs_certification(t.scenario)]
    assert len(faults) >= 4 and all(t.episodes >= CERTIFICATION_EPISODES for t in faults)
    assert [(s.scenario, s.episodes, s.seed) for s in leaderboard.track_suites()] == [
        (t.scenario, t.episodes, t.seed) for t in leaderboard.TRACKS
    ]


def test_agents_trained_on_the_nominal_scenario_fly_its_fault_tracks():
    thrust_loss = next(t for t in leaderboard.TRACKS if t.scenario == "falcon9-leo200-thrust-loss")
    assert thrust_loss.agents_of == "falcon9-leo200"
    flown = leaderboard.shipped_policies(thrust_loss.scenario, thrust_loss.agents_of)
    assert "ppo" in flown and "ppo-3d" not in flown and "upfg" in flown
    assert "ppo" not in leaderboard.shipped_policies(thrust_loss.scenario)


def test_a_fault_track_needs_a_certification_size_campaign(monkeypatch):
    monkeypatch.setattr(leaderboard, "needs_certification", lambda scenario: scenario == "faulty")
    with pytest.raises(ValueError, match="certification track and needs episodes >= 1705"):
        leaderboard.Track("faulty", ("mass-law",))
    track = leaderboard.Track("faulty", ("mass-law",), leaderboard.CERTIFICATION_EPISODES)
    assert track.episodes == 1705
    with pytest.raises(ValueError, match="episodes = 0 must be >= 1"):
        leaderboard.Track(DEFAULT_SCENARIO, ("mass-law",), 0)


@pytest.fixture
def fault_scenario(tmp_path):
    """A scenario file standing in for a fault preset (``falcon9-leo200-thrust-loss``)."""
    path = tmp_path / "falcon9-leo200-thrust-loss.toml"
    sc = replace(SCENARIOS[DEFAULT_SCENARIO], name="falcon9-leo200-thrust-loss")
    path.write_text(dumps_scenario(sc))
    return str(path)


def test_a_fault_track_is_one_line_and_flies_at_its_own_size(monkeypatch, fault_scenario):
    fault_track = leaderboard.Track(
        fault_scenario, ("mass-law",), leaderboard.CERTIFICATION_EPISODES
    )
    monkeypatch.setattr(leaderboard, "TRACKS", (*leaderboard.TRACKS[:2], fault_track))
    sizes = [(s.scenario, s.episodes) for s in leaderboard.track_suites()]
    assert sizes == [("falcon9-leo200", 200), ("falcon9-iss", 200), (fault_scenario, 1705)]
    # named on the command line, a track keeps its size; --episodes overrides every suite
    assert [s.episodes for s in leaderboard.track_suites([fault_scenario])] == [1705]
    assert [s.episodes for s in leaderboard.track_suites([fault_scenario], 4)] == [4]
    # a fault scenario that is no track is flown at the certification size too
    monkeypatch.setattr(leaderboard, "TRACKS", leaderboard.TRACKS[:2])
    monkeypatch.setattr(leaderboard, "needs_certification", lambda s: s == fault_scenario)
    assert [s.episodes for s in leaderboard.track_suites([fault_scenario])] == [1705]
    assert [s.episodes for s in leaderboard.track_suites(["sivb-parking185"])] == [200]


def test_leaderboard_run_flies_each_track_at_its_own_size(monkeypatch, tmp_path, fault_scenario):
    fault_track = leaderboard.Track(
        fault_scenario, ("mass-law",), leaderboard.CERTIFICATION_EPISODES
    )
    monkeypatch.setattr(leaderboard, "TRACKS", (*leaderboard.TRACKS[:2], fault_track))
    flown = []

    def fake_run(suites, results, **options):
        flown.extend((s.scenario, s.episodes, s.seed) for s in suites)
        return []

    monkeypatch.setattr(leaderboard, "run", fake_run)
    (tmp_path / "x.json").write_text("{}")  # listed, never read: load is replaced
    monkeypatch.setattr(leaderboard, "load", lambda paths: [])
    monkeypatch.setattr(leaderboard, "render", lambda documents, **kw: "")
    assert cli.main(["leaderboard", "--run", "--results", str(tmp_path)]) == 0
    assert flown == [("falcon9-leo200", 200, 0), ("falcon9-iss", 200, 0), (fault_scenario, 1705, 0)]
    flown.clear()
    args = ["leaderboard", "--run", "--results", str(tmp_path), "--episodes", "3", "--seed", "2"]
    assert cli.main(args) == 0
    assert flown == [("falcon9-leo200", 3, 2), ("falcon9-iss", 3, 2), (fault_scenario, 3, 2)]


def test_faults_on_or_a_navigation_model_make_a_certification_scenario(monkeypatch):
    @dataclass(frozen=True)
    class Faults:  # stands for the scenario's fault models: all off by default
        thrust_loss_probability: float = 0.0

    cases = {
        "plain": SimpleNamespace(),
        "off": SimpleNamespace(faults=Faults(), navigation=None),
        "thrust-loss": SimpleNamespace(faults=Faults(0.5), navigation=None),
        "navigation": SimpleNamespace(faults=Faults(), navigation=object()),
    }
    monkeypatch.setattr(leaderboard, "resolve_suite_scenario", cases.__getitem__)
    assert {name: leaderboard.needs_certification(name) for name in cases} == {
        "plain": False,
        "off": False,
        "thrust-loss": True,
        "navigation": True,
    }


def test_the_readme_takes_the_nominal_tracks_and_the_docs_page_the_fault_tracks():
    assert [t.scenario for t in leaderboard.NOMINAL_TRACKS] == ["falcon9-leo200", "falcon9-iss"]
    assert set(leaderboard.FAULT_TRACKS) == set(leaderboard.TRACKS) - set(
        leaderboard.NOMINAL_TRACKS
    )
    assert all(leaderboard.needs_certification(t.scenario) for t in leaderboard.FAULT_TRACKS)
    with pytest.raises(leaderboard.ResultsMismatchError, match="thrust-loss track"):
        leaderboard.render([], only_tracks=True, track_set=leaderboard.FAULT_TRACKS)
