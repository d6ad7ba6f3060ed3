"""The 3-D guidance benchmark's tables: built from records, the targets judged, the docs markers."""

import math

from ascent_gym.envs.task.files import replace_section
from ascent_gym.experiments.benchmarks import guidance3d as bench


def _info(pe_m, ap_m, wedge_deg, kg, termination="cutoff"):
    error = math.hypot(
        math.hypot(pe_m, ap_m) / math.sqrt(2) / 1e3, 6578.0 * math.radians(wedge_deg)
    )
    return {
        "periapsis_error_m": pe_m,
        "apoapsis_error_m": ap_m,
        "wedge_rad": math.radians(wedge_deg),
        "propellant_used_kg": kg,
        "termination": termination,
        "insertion_error_km": error,
        "success": termination == "cutoff" and max(abs(pe_m), abs(ap_m)) <= 1e3,
    }


def test_the_nominal_table_gives_the_excess_over_the_optimum_and_judges_the_targets():
    records = {
        "falcon9-iss": {
            "upfg": _info(2.3, 7.0, 4e-7, 102359.0),
            "mass-law-yaw": _info(-4.9, -150.0, 2e-4, 102362.1),  # apoapsis off by 150 m
            "open-loop": _info(0.0, 0.0, 0.3, 102349.0),  # the plane missed
        }
    }
    text = bench.nominal_table(records, {"falcon9-iss": 102358.8})
    rows = [line for line in text.splitlines() if line.startswith("| falcon9-iss")]
    assert rows[0] == (
        "| falcon9-iss | upfg | +0.0023 | +0.0070 | 4.00e-07 | 102359.0 | +0.2 (+0.0002 %) | yes |"
    )
    assert rows[1].endswith("| -0.1500 | 2.00e-04 | 102362.1 | +3.3 (+0.0032 %) | no |")
    assert rows[2].endswith("| 3.00e-01 | 102349.0 | -9.8 (-0.0096 %) | no |")
    assert "within 0.1 km and the plane within 0.01 deg" in text
    assert not bench.meets_target(_info(1.0, 1.0, 1e-4, 1.0, termination="exhausted"))


def test_the_dispersed_table_gives_medians_percentiles_and_successes():
    infos = [_info(10.0 * k, 0.0, 1e-3 * k, 1.0) for k in range(1, 21)]
    infos[-1]["success"] = False
    text = bench.dispersed_table({"falcon9-sso": {"upfg": infos}})
    assert "(20 episodes, episode i seeded episode_seed(0, i)" in text
    row = next(line for line in text.splitlines() if line.startswith("| falcon9-sso"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[:2] == ["falcon9-sso", "upfg"]
    assert cells[4] == "1.05e-02" and cells[5] == "1.91e-02"  # wedge median, p95 (deg)
    assert cells[6] == "19/20"


def test_the_docs_page_has_the_markers_and_only_the_section_changes(tmp_path):
    page = bench.DOCS_PAGE.read_text(encoding="utf-8")
    assert page.index("## The 3-D task") < page.index(bench.BEGIN) < page.index(bench.END)
    copy = tmp_path / "baselines.md"
    copy.write_text(page, encoding="utf-8")
    replace_section(copy, bench.BEGIN, bench.END, "TABLES")
    new = copy.read_text(encoding="utf-8")
    assert f"{bench.BEGIN}\nTABLES\n{bench.END}" in new
    assert new.startswith(page.split(bench.BEGIN)[0]) and new.endswith(page.split(bench.END)[1])
