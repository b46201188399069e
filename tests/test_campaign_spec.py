"""Campaign specs and cases without FMUs: validation errors, the built-in spec, case files."""

from __future__ import annotations

import json
import math
import tomllib

import pytest

from components.fault_fmu.injector import FaultInjector, InjectorParams
from orchestration.campaign.cases import make_cases, rerun_template, write_cases
from orchestration.campaign.errors import CampaignSpecError
from orchestration.campaign.spec import load_spec
from orchestration.cli import main
from orchestration.scenario import load_scenario

GOOD = """
name = "t"
controllers = ["pid"]
step = 0.01
stop_time = 5.0
n = 6
seed = 4
[dimensions]
rotor_set = ["single", "opposite"]
loe = { uniform = [0.2, 0.7] }
fault_time = { uniform = [1.0, 4.0] }
"""


def write(tmp_path, text, name="spec.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


BAD = [
    ("colour = 1\n" + GOOD, "colour", "unknown key"),
    (GOOD.replace('["pid"]', '["pidd"]'), "controllers[0]", "unknown controller"),
    (GOOD.replace('["pid"]', '["pid", "PID"]'), "controllers[1]", "listed twice"),
    (GOOD.replace('["pid"]', '["nope.fmu"]'), "controllers[0]", "not found"),
    (GOOD.replace("step = 0.01", "step = -1.0"), "step", "positive"),
    (GOOD.replace("stop_time = 5.0", "stop_time = 5.005"), "stop_time", "whole number"),
    (GOOD.replace("n = 6", "n = 0"), "n", "at least one"),
    (GOOD.replace("n = 6", "n = 2.5"), "n", "whole number"),
    (GOOD.replace("seed = 4", "seed = -3"), "seed", "whole number"),
    (GOOD.replace('name = "t"', 'name = "t"\ntrack = "moon"'), "track", "one of"),
    (GOOD.replace('name = "t"', 'name = "t"\nsampler = "sobol"'), "sampler", "one of"),
    (GOOD.replace('name = "t"', 'name = "t"\nbase_scenario = "mars"'), "base_scenario", "unknown"),
    (GOOD.replace("[0.2, 0.7]", "[0.2, 0.95]"), "dimensions.loe", "[0, 0.9]"),
    (GOOD.replace("[0.2, 0.7]", "[0.7, 0.2]"), "dimensions.loe.uniform", "out of order"),
    (GOOD.replace("[1.0, 4.0]", "[1.0, 5.0]"), "dimensions.fault_time", "stop_time"),
    (GOOD.replace('["single", "opposite"]', '["triple"]'), "dimensions.rotor_set[0]", "'1+3'"),
    (GOOD.replace('["single", "opposite"]', '["2+2"]'), "dimensions.rotor_set[0]", "twice"),
    (GOOD.replace("fault_time = { uniform = [1.0, 4.0] }", ""), "dimensions.rotor_set", "needs"),
    (GOOD + "drop_mass = 0.5\n", "dimensions.drop_mass", "needs dimensions.drop_time"),
    (GOOD + "drop_mass = 1.9\ndrop_time = 2.0\n", "dimensions.drop_mass", "mass0"),
    (GOOD + "gust_duration = 1.0\n", "dimensions.gust_duration", "needs"),
    (GOOD + "wind = 3\n", "dimensions.wind", "unknown dimension"),
    (GOOD + "bias = { normal = [0, 1] }\n", "dimensions.bias", "expected a number"),
    (GOOD.replace('name = "t"', 'name = "t"\nsampler = "grid"'), "dimensions.loe.uniform", "grid"),
    (
        GOOD.replace('name = "t"', 'name = "t"\nsampler = "grid"')
        .replace("{ uniform = [0.2, 0.7] }", "{ values = [0.2, 0.7] }")
        .replace("{ uniform = [1.0, 4.0] }", "{ linspace = [1.0, 4.0, 3] }"),
        "n",
        "grid of the dimensions has 48 cases",
    ),
    ("n = ", "not a valid TOML spec", "Invalid value"),
]


@pytest.mark.parametrize(("text", "key", "phrase"), BAD, ids=[b[1] for b in BAD])
def test_a_bad_spec_is_one_line_naming_the_key_and_exit_2(tmp_path, capsys, text, key, phrase):
    spec = write(tmp_path, text)
    with pytest.raises(CampaignSpecError) as e:
        load_spec(spec)
    msg = str(e.value)
    assert msg.startswith(f"{spec}: ") and f" {key}" in msg and phrase in msg, msg
    assert "\n" not in msg
    code = main(["campaign", "--spec", str(spec), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err == f"uavcosim campaign: error: {msg}"
    assert not (tmp_path / "out").exists()


def test_unknown_spec_name_and_a_non_empty_folder_are_refused(tmp_path, capsys):
    assert main(["campaign", "--spec", "no-such-spec", "--out", str(tmp_path / "o")]) == 2
    assert "single-rotor" in capsys.readouterr().err  # the built-ins are named
    out = tmp_path / "busy"
    out.mkdir()
    (out / "x").write_text("")
    spec = write(tmp_path, GOOD)
    assert main(["campaign", "--spec", str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not empty" in err and "--resume" in err


def test_cli_overrides_are_validated_like_the_file(tmp_path, capsys):
    spec = write(tmp_path, GOOD)
    assert main(["campaign", "--spec", str(spec), "--out", str(tmp_path / "o"), "--seed", "-1"])
    assert "seed" in capsys.readouterr().err
    loaded = load_spec(spec, {"n": 9, "seed": 11, "controllers": ["qanftc", "sosmc"]})
    assert (loaded.n, loaded.seed, loaded.controllers) == (9, 11, ("qanftc", "sosmc"))


def test_the_builtin_single_rotor_spec():
    s = load_spec("single-rotor")
    assert s.controllers == ("qanftc", "sosmc", "pid") and s.track == "paper"
    assert (s.n, s.sampler, s.step, s.stop_time) == (300, "monte-carlo", 0.001, 70.0)
    assert s.base_scenario == "nominal" and set(s.dimensions) == {"rotor_set", "loe", "fault_time"}
    cases = make_cases(s)
    assert len(cases) == 300
    assert {c.rotor_set for c in cases} == {"1", "2", "3", "4"}
    assert all(0.2 <= c.values["loe_a"] <= 0.7 for c in cases)
    assert all(10.0 <= c.values["fault_time"] <= 60.0 for c in cases)
    assert all(math.isnan(c.values["loe_b"]) for c in cases)
    assert make_cases(load_spec("single-rotor")) == cases  # the seed fixes every case


def test_a_case_file_is_a_scenario_file_with_the_sampled_events(tmp_path):
    text = GOOD.replace('name = "t"', 'name = "t"\nbase_scenario = "paper"') + (
        "bias = -0.25\ngust_magnitude = { uniform = [0.5, 2.0] }\n"
        "gust_direction = { uniform = [0.0, 6.283] }\ngust_start = 2.0\n"
        "gust_duration = { uniform = [0.5, 1.5] }\ndrop_mass = 0.3\ndrop_time = 3.0\n"
    )
    spec = load_spec(write(tmp_path, text))
    cases = make_cases(spec)
    write_cases(cases, tmp_path / "out")
    for c in cases:
        sc = load_scenario(tmp_path / "out" / "cases" / f"{c.case_id}.toml")
        assert sc.events == c.events and sc.seed == c.seed and sc.stop_time == 5.0
        v = c.values
        mine = [e for e in sc.events if e["target"].startswith("rotor")]
        rotors = [int(r) for r in c.rotor_set.split("+")]
        # replace_faults: the paper's rotor faults (25 s, 50 s) and payload drop are gone
        assert {e["target"] for e in mine} == {f"rotor{r}" for r in rotors}
        assert all(e["time"] == v["fault_time"] for e in mine)
        loss = {e["target"]: e["value"] for e in mine if e["action"] == "loss"}
        assert loss[f"rotor{rotors[0]}"] == v["loe_a"]
        if len(rotors) == 2:
            assert loss[f"rotor{rotors[1]}"] == v["loe_b"]
        assert [e["value"] for e in mine if e["action"] == "bias"] == [-0.25] * len(rotors)
        gust = {e["target"]: e for e in sc.events if e["action"] == "add" and "until" in e}
        m, d = v["gust_magnitude"], v["gust_direction"]
        assert math.hypot(gust["d_x"]["value"], gust["d_y"]["value"]) == pytest.approx(m)
        assert math.atan2(gust["d_y"]["value"], gust["d_x"]["value"]) % (2 * math.pi) == (
            pytest.approx(d)
        )
        assert gust["d_x"]["until"] == 2.0 + v["gust_duration"]
        assert [e for e in sc.events if e["target"] == "mass"] == [
            {"time": 3.0, "target": "mass", "action": "add", "value": -0.3}
        ]
        # the Table 4 disturbances of the base scenario stay
        assert {"time": 15.0, "target": "d_y", "action": "set", "value": 1.0} in sc.events
        inj = FaultInjector(InjectorParams(events=json.dumps(sc.events), mass0=sc.mass0))
        eff, bias, rest = inj.active(4.9)
        assert rest[-1] == pytest.approx(1.87 - 0.3)
        assert eff[rotors[0] - 1] == pytest.approx(1 - v["loe_a"])


def test_replace_faults_false_keeps_the_base_faults(tmp_path):
    text = GOOD.replace('name = "t"', 'name = "t"\nbase_scenario = "paper"\nreplace_faults = false')
    text = text.replace("stop_time = 5.0", "stop_time = 70.0")
    cases = make_cases(load_spec(write(tmp_path, text)))
    for c in cases:
        assert {"time": 25.0, "target": "rotor1", "action": "loss", "value": 0.25} in c.events
        assert {"time": 40.0, "target": "mass", "action": "set", "value": 1.1} in c.events


def test_the_rerun_command_is_what_run_parses(tmp_path):
    from orchestration.cli import build_parser

    spec = load_spec(write(tmp_path, GOOD))
    cmd = rerun_template(spec, tmp_path / "out", "c0003").format(controller="pid").split()
    assert cmd[:2] == ["uavcosim", "run"]
    args = build_parser().parse_args(cmd[1:])
    assert args.scenario == str(tmp_path / "out" / "cases" / "c0003.toml")
    assert (args.controller, args.track, args.step, args.stop_time) == ("pid", "paper", 0.01, 5.0)
    assert args.algorithm == "gauss-seidel"


def test_the_case_file_round_trips_floats_exactly(tmp_path):
    spec = load_spec(write(tmp_path, GOOD))
    for c in make_cases(spec):
        data = tomllib.loads(c.text)
        assert [e["time"] for e in data["events"]] == [e["time"] for e in c.events]
        assert [e["value"] for e in data["events"]] == [e["value"] for e in c.events]
