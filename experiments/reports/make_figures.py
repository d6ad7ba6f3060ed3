"""Regenerate the README's figures: ``python -m ascent_gym.experiments.reports.make_figures``.

* ``experiments/figures/nominal_episode.png``: one nominal ``AscentEnv-v0`` episode on the default
  scenario, flown by the open-loop targeted burn (the finite-burn targeter's plan).
* ``experiments/figures/falcon9-leo200__dispersed200__{errors,cdf,median_episodes}.png``: the
  leaderboard suite's plots for the shipped policies (the same as ``ascent demo`` writes).
"""

from __future__ import annotations

import io
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ascent_gym.envs.shells.render import draw_frame, speed
from ascent_gym.envs.task.files import write_bytes_atomic

FIGURES = Path(__file__).resolve().parents[1] / "figures"


def nominal_episode_figure(path: Path = FIGURES / "nominal_episode.png") -> dict[str, float]:
    """Fly one nominal episode with the open-loop plan, save the figure, return its end info."""
    from ascent_gym.envs.task.scenarios import DEFAULT_SCENARIO, scenario_from_name
    from ascent_gym.experiments.evaluation.flights import trace_episode
    from ascent_gym.experiments.evaluation.suite import Suite

    sc = scenario_from_name(DEFAULT_SCENARIO)
    steps = trace_episode("open-loop", Suite(DEFAULT_SCENARIO, episodes=1, dispersions=False), 0)
    rows = [
        (
            s["time_s"],
            s["downrange_rad"],
            s["altitude_m"],
            s["pitch_rad"],
            speed(s["radial_speed_m_s"], s["horizontal_speed_m_s"]),
        )
        for s in steps[1:]
    ]
    info = steps[-1]
    figure = Figure(figsize=(6, 6), dpi=100)
    FigureCanvasAgg(figure)
    title = (
        f"{sc.name}, nominal, open-loop targeted burn: {info['termination']} at "
        f"{info['burn_time_s']:.1f} s, insertion error {info['insertion_error_km']:.3f} km"
    )
    draw_frame(figure, rows, sc.body.radius_m, sc.target.periapsis_altitude_m, title)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    write_bytes_atomic(path, buffer.getvalue())
    return info


def leaderboard_figures() -> list[Path]:
    """Evaluate the shipped baselines on the default suite and plot them into FIGURES."""
    from ascent_gym.experiments.evaluation.protocol import evaluate
    from ascent_gym.experiments.evaluation.suite import Suite
    from ascent_gym.experiments.reports.leaderboard import shipped_policies
    from ascent_gym.experiments.reports.plot_results import write_plots

    suite = Suite()
    documents = [{**evaluate(spec, suite).to_json()} for spec in shipped_policies(suite.scenario)]
    # a fixed stem: the README links these names
    return write_plots(documents, FIGURES, stem=f"{suite.scenario}__dispersed{suite.episodes}")


def main() -> None:
    """Write every figure and say where."""
    for path in leaderboard_figures():
        print(f"wrote {path}")
    info = nominal_episode_figure()
    print(
        f"nominal episode: {info['termination']}, insertion error "
        f"{info['insertion_error_km']:.4f} km -> {FIGURES / 'nominal_episode.png'}"
    )


if __name__ == "__main__":
    main()
