"""The rate benchmarks' ``--docs`` sections: markers on the page, and only the section rewritten."""

import pytest

from ascent_gym.envs.task.files import replace_section
from ascent_gym.experiments.benchmarks import dynamics_rate, env_rate, executors, training_rate
from ascent_gym.experiments.benchmarks.machine import DOCS_PAGE, machine_summary

SECTIONS = {
    dynamics_rate: lambda: dynamics_rate.docs_text(1e5, 2e5, 4e6, 4e6),
    env_rate: lambda: env_rate.docs_text(1e5, 8e4, 2e6, 6.0, 120.0),
    training_rate: lambda: training_rate.docs_text(
        "PPO", 2e4, [("plain agent", 1e4, "50,000", "2.50")]
    ),
    executors: lambda: executors.docs_text(
        "2000 episodes",
        [("serial", 2.0, 1000.0, 8, 3.0, 0.0), ("local", 1.0, 2000.0, 8, 1.5, 0.2)],
        [],
        True,
    ),
}


@pytest.mark.parametrize("module", list(SECTIONS), ids=lambda m: m.__name__.rsplit(".", 1)[1])
def test_the_docs_page_has_the_markers_and_only_the_section_changes(module, tmp_path):
    page = DOCS_PAGE.read_text(encoding="utf-8")
    assert page.index(module.BEGIN) < page.index(module.END)
    copy = tmp_path / "benchmarks.md"
    copy.write_text(page, encoding="utf-8")
    text = SECTIONS[module]()
    replace_section(copy, module.BEGIN, module.END, text)
    new = copy.read_text(encoding="utf-8")
    assert f"{module.BEGIN}\n{text}\n{module.END}" in new
    before, after = page.split(module.BEGIN)[0], page.split(module.END)[1]
    assert new.startswith(before) and new.endswith(after)
    assert machine_summary() in text and "x " in text


def test_the_executors_section_gives_the_speed_up_over_serial():
    text = SECTIONS[executors]()
    assert "| local | 1.00 | 2000 | 2.00 |" in text and "identical" in text
