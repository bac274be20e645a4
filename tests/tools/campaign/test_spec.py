"""Campaign specs: every mistake is refused before a run starts, naming the file, the key and what is allowed."""

from __future__ import annotations

import pytest

from tools.campaign.spec import SpecError, load_spec

GOOD = """
[campaign]
scenario = "robustness"
runs = 3
seed = 1
[dispersions.model_error]
inertia = { distribution = "uniform", loc = -0.3, scale = 0.6 }
[dispersions.current]
speed_ms = { distribution = "halfnorm", scale = 0.2 }
[dispersions.thruster_failure]
count = { distribution = "randint", low = 0, high = 2 }
time_s = { distribution = "uniform", loc = 0, scale = 30 }
"""


def write(tmp_path, text: str):
    path = tmp_path / "spec.toml"
    path.write_text(text)
    return path


def test_a_good_spec_is_read_with_its_dispersions_in_a_fixed_order(tmp_path):
    spec = load_spec(write(tmp_path, GOOD))
    assert (spec.scenario, spec.vehicle, spec.runs, spec.seed) == ("robustness", "bluerov2_heavy", 3, 1)
    assert [d.key for d in spec.dispersions] == ["model_error.inertia", "current.speed_ms",
                                                 "thruster_failure.count", "thruster_failure.time_s"]
    assert spec.dispersions[0].describe() == "uniform(loc=-0.3, scale=0.6)"


@pytest.mark.parametrize("change, key, says", [
    (("scenario = \"robustness\"", "scenario = \"barrel_roll\""), "campaign.scenario", "choose one of robustness"),
    (("runs = 3", "runs = 0"), "campaign.runs", "whole number >= 1"),
    (("seed = 1\n", ""), "campaign.seed", "missing"),
    (("[campaign]", "[campaign]\nrunz = 4"), "campaign.runz", "allows scenario, vehicle, runs, seed, rate_hz"),
    (("[dispersions.current]", "[dispersions.currents]"), "dispersions.currents", "allows model_error, current"),
    (("inertia =", "inertial ="), "dispersions.model_error.inertial", "allows inertia, damping_linear"),
    (("\"halfnorm\"", "\"gaussian\""), "dispersions.current.speed_ms.distribution",
     "not a scipy.stats distribution"),
    (("loc = -0.3, scale = 0.6", "loc = -0.3, width = 0.6"), "dispersions.model_error.inertia.width",
     "uniform takes loc, scale"),
    (("{ distribution = \"halfnorm\", scale = 0.2 }", "{ distribution = \"norm\", scale = 0.2 }"),
     "dispersions.current.speed_ms", "must be >= 0"),
    (("loc = -0.3, scale = 0.6", "loc = -1.3, scale = 0.6"), "dispersions.model_error.inertia", "must be > -1"),
    (("low = 0, high = 2", "low = 2, high = 0"), "dispersions.thruster_failure.count",
     "randint(low=2, high=0)"),
    (("count = { distribution = \"randint\", low = 0, high = 2 }", "count = 1.5"),
     "dispersions.thruster_failure.count", "whole number"),
    (("scale = 30", "scale = \"thirty\""), "dispersions.thruster_failure.time_s.scale", "not a finite number"),
])
def test_a_mistake_names_the_file_the_key_and_what_is_allowed(tmp_path, change, key, says):
    path = write(tmp_path, GOOD.replace(*change))
    with pytest.raises(SpecError) as err:
        load_spec(path)
    text = str(err.value)
    assert text.startswith(f"{path}: {key}"), text
    assert says in text, text


def test_scenario_settings_are_checked_against_the_scenario(tmp_path):
    path = write(tmp_path, GOOD + "[scenario]\nmoves = [\"loop the loop\"]\n")
    with pytest.raises(SpecError, match=r"scenario.moves: .*a list of move names from goto 2 0 3 yaw 90"):
        load_spec(path)
    streamed = GOOD.replace("\"robustness\"", "\"steps\"") + "[scenario]\noptions = { hold_z = 3 }\n"
    with pytest.raises(SpecError, match=r"spec.toml: scenario: scenario steps: option 'hold_z=3' is not KEY=VALUE"):
        load_spec(write(tmp_path, streamed))


def test_a_file_that_is_not_toml_says_so(tmp_path):
    with pytest.raises(SpecError, match=r"spec.toml: not valid TOML"):
        load_spec(write(tmp_path, "[campaign\nruns = 1"))
    with pytest.raises(SpecError, match=r"nothere.toml: cannot read"):
        load_spec(tmp_path / "nothere.toml")
