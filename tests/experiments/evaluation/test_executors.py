import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ascent_gym.experiments.evaluation.executors import chunked, map_chunks
from ascent_gym.experiments.evaluation.protocol import EvaluationError, evaluate
from ascent_gym.experiments.evaluation.results_files import read_results, write_results
from ascent_gym.experiments.evaluation.suite import Suite

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # faulty_policy, for local worker processes

SUITE = Suite(episodes=32, seed=4)


def _deterministic(results):
    """A results document less what describes the run rather than the episodes."""
    doc = results.to_json()
    doc.pop("timing")
    return doc


@pytest.fixture(scope="module")
def serial():
    return evaluate("mass-law", SUITE, executor="serial", chunk_size=8)


@pytest.mark.slow
def test_local_processes_give_the_serial_results_bit_for_bit(serial):
    local = evaluate("mass-law", SUITE, executor="local", workers=2, chunk_size=8)
    assert local.timing["chunks"] == 4 and local.timing["executor"] == "local"
    assert _deterministic(local) == _deterministic(serial)
    # chunking does not matter either, nor batched vs one episode at a time
    whole = evaluate("mass-law", SUITE, executor="serial")
    single = evaluate("mass-law", SUITE, executor="serial", batched=False, chunk_size=5)
    assert _deterministic(whole) == _deterministic(serial) == _deterministic(single)
    assert [r["index"] for r in serial.episodes] == list(range(32))


def test_a_grown_campaign_keeps_its_old_episodes(serial):
    grown = evaluate("mass-law", Suite(episodes=40, seed=4), executor="serial")
    assert grown.episodes[:32] == serial.episodes


@pytest.mark.slow
def test_a_failing_episode_is_reported_by_index_and_the_others_are_kept(tmp_path):
    import faulty_policy as fp

    spec = "python:faulty_policy:FailsOnOneEpisode"
    for executor in ("serial", "local"):
        with pytest.raises(EvaluationError, match=r"1 of 12 episodes raised \(episode 5") as err:
            evaluate(spec, fp.SUITE, executor=executor, workers=2)
        kept = err.value.results
        assert [e["index"] for e in kept.errors] == [fp.BAD_INDEX]
        assert "RuntimeError: sensor fault" in kept.errors[0]["error"]
        assert [r["index"] for r in kept.episodes] == [i for i in range(12) if i != fp.BAD_INDEX]
        reference = evaluate("mass-law", fp.SUITE, batched=False, executor="serial").episodes
        assert kept.episodes == [r for r in reference if r["index"] != fp.BAD_INDEX]
    # the partial campaign is written apart and never ranked
    partial = write_results(kept, tmp_path / "x.partial.json")
    assert json.loads(partial.read_text())["errors"][0]["index"] == fp.BAD_INDEX
    with pytest.raises(ValueError, match="partial campaign"):
        read_results(partial)


def test_a_bad_spec_fails_once_with_its_message():
    with pytest.raises(ValueError, match="unknown policy spec 'nope'"):
        evaluate("nope", SUITE, executor="local", workers=2)
    with pytest.raises(ValueError, match="unknown executor"):
        evaluate("mass-law", SUITE, executor="dask")
    with pytest.raises(ValueError, match="workers"):
        evaluate("mass-law", SUITE, workers=0)
    with pytest.raises(ValueError, match="address is for the ray executor"):
        evaluate("mass-law", SUITE, executor="local", address="auto")


def test_without_ray_the_ray_executor_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(ValueError, match=r"pip install 'ascent-gym\[ray\]'"):
        evaluate("mass-law", SUITE, executor="ray")


def test_map_chunks_keeps_chunk_order_and_isolates_failures():
    chunks = chunked(10, 3)
    assert chunks == [[0, 1, 2], [3, 4, 5], [6, 7, 8], [9]]
    out = map_chunks(_square_unless_seven, (), chunks, executor="local", workers=2)
    assert out[0] == [0, 1, 4] and out[1] == [9, 16, 25] and out[3] == [81]
    assert out[2].items == (6, 7, 8) and out[2].error == "ValueError: seven"


def _square_unless_seven(chunk):
    if 7 in chunk:
        raise ValueError("seven")
    return [i * i for i in chunk]


# ---- Ray (the ray extra; one local instance per test session) --------------------------


@pytest.fixture(scope="session")
def ray_instance():
    ray = pytest.importorskip("ray")
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        runtime_env={"env_vars": {"PYTHONPATH": os.pathsep.join([str(HERE), *sys.path])}},
    )
    yield ray
    ray.shutdown()


@pytest.mark.ray
def test_ray_gives_the_serial_results_bit_for_bit(serial, ray_instance):
    job = ray_instance.get_runtime_context().get_job_id()
    on_ray = evaluate("mass-law", SUITE, executor="ray", chunk_size=8)
    assert on_ray.timing["executor"] == "ray" and on_ray.timing["chunks"] == 4
    assert _deterministic(on_ray) == _deterministic(serial)
    # the running instance was used, not re-initialised
    assert ray_instance.get_runtime_context().get_job_id() == job


@pytest.mark.ray
def test_ray_flies_the_3d_task_bit_for_bit_as_serial(ray_instance):
    suite = Suite("falcon9-iss", episodes=12, seed=4)
    serial_3d = evaluate("mass-law-yaw", suite, executor="serial", chunk_size=4)
    on_ray = evaluate("mass-law-yaw", suite, executor="ray", chunk_size=4)
    assert on_ray.timing["executor"] == "ray" and on_ray.timing["chunks"] == 3
    assert _deterministic(on_ray) == _deterministic(serial_3d)
    assert "wedge_rad" in on_ray.episodes[0]  # 3-D records: the plane is scored


@pytest.mark.ray
def test_ray_reports_a_failing_episode_and_keeps_the_rest(ray_instance):
    import faulty_policy as fp

    with pytest.raises(EvaluationError) as err:
        evaluate("python:faulty_policy:FailsOnOneEpisode", fp.SUITE, executor="ray")
    assert [e["index"] for e in err.value.results.errors] == [fp.BAD_INDEX]
    assert len(err.value.results.episodes) == 11


@pytest.mark.ray
def test_targeting_monte_carlo_on_ray_equals_the_serial_run(ray_instance):
    from ascent_gym.envs.targeting.monte_carlo import run_monte_carlo
    from ascent_gym.envs.task.ignition import plan_ignition
    from ascent_gym.envs.task.scenarios import SCENARIOS
    from ascent_gym.experiments.targeting import target_campaign

    sc = SCENARIOS["falcon9-leo200"]
    plan = plan_ignition(sc)
    direct = run_monte_carlo(plan.problem, plan.result, sc.dispersions, 60, 3)
    old = target_campaign.CHUNK_SAMPLES
    target_campaign.CHUNK_SAMPLES = 16  # several tasks
    try:
        on_ray = target_campaign.monte_carlo(
            plan.problem, plan.result, sc.dispersions, 60, 3, executor="ray"
        )
    finally:
        target_campaign.CHUNK_SAMPLES = old
    assert on_ray.records == direct.records
    assert on_ray.statistics() == direct.statistics()


@pytest.mark.ray
def test_a_two_trial_sweep_reports_and_checkpoints_each_trial(ray_instance, tmp_path):
    from ascent_gym.agents.ppo import PPOAgent
    from ascent_gym.experiments.training.sweep import sweep

    summary = sweep(
        "ppo",
        [0, 1],
        # the shipped block's behaviour-cloning warm start (minutes) is not what is tested here
        space={"n_steps": 32, "batch_size": 64, "n_epochs": 1, "behaviour_cloning": None},
        storage=tmp_path,
        timesteps=256,
        n_envs=4,
        eval_every=128,
        eval_episodes=3,
    )
    table = summary.table()
    print(table)
    assert [r["seed"] for r in summary.rows] == [0, 1]
    assert all(r["timesteps"] == 256 for r in summary.rows)
    assert summary.best in summary.rows and "final median insertion error over 2" in table
    assert summary.rows[0]["final_km"] != summary.rows[1]["final_km"]  # seeds differ
    for row in summary.rows:  # each trial's last checkpoint is a safely loadable agent
        import gymnasium as gym

        agent = PPOAgent(row["checkpoint"], gym.make("AscentEnv-v0").unwrapped)
        assert agent.metadata["record"] == {}
    assert (tmp_path / "ppo-sweep" / "runs").is_dir()


def test_cli_writes_a_failed_campaign_only_as_a_partial_file(tmp_path, capsys):
    from ascent_gym.experiments.cli import main

    args = ["evaluate", "python:faulty_policy:FailsOnOneEpisode", "--episodes", "12"]
    args += ["--seed", "21", "--results", str(tmp_path), "--executor", "serial"]
    assert main(args) == 1
    files = sorted(p.name for p in tmp_path.iterdir())
    assert len(files) == 1 and files[0].endswith(".partial.json")
    err = capsys.readouterr().err
    assert "episode 5 (seed" in err and "sensor fault" in err
    # the leaderboard ignores it (and says there is nothing to rank)
    assert main(["leaderboard", "--results", str(tmp_path)]) == 1


_THREADS_AFTER_RAY = """
import torch


def threads(chunk):
    return torch.get_num_threads()


if __name__ == "__main__":
    import ray
    from ascent_gym.agents.threads import set_torch_threads
    from ascent_gym.experiments.evaluation.executors import map_chunks

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    first = map_chunks(threads, (), [[0], [1]], executor="local", workers=2)
    set_torch_threads(2)  # after the fork server started with the old environment
    second = map_chunks(threads, (), [[0], [1]], executor="local", workers=2)
    print(first, second)
"""


@pytest.mark.ray
def test_fork_server_workers_get_the_callers_torch_thread_count(tmp_path):
    """With Ray up, local workers come from a fork server: they still get today's count."""
    pytest.importorskip("ray")  # the ray extra (the quick start does not install it)
    script = tmp_path / "threads_after_ray.py"
    script.write_text(_THREADS_AFTER_RAY)
    env = {k: v for k, v in os.environ.items() if k != "ASCENT_TORCH_THREADS"}
    out = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, env=env, timeout=300
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "[1, 1] [2, 2]"
