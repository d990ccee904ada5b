"""Mission schema: round trip, SI conversion, envelope merging, each mission type."""

from __future__ import annotations

import math
import os

import pytest
from _missions import EXAMPLE, radar, reconfiguration, rigid, write

from mission.errors import InputError
from mission.schema import (
    load_mission,
    load_mission_file,
    mission_to_yaml,
    parse_mission_text,
    resolve_airframe,
    to_spec,
)
from planner.core.airframes import AIRFRAMES
from planner.core.envelope import Envelope


@pytest.mark.parametrize("build", [rigid, reconfiguration, radar], ids=lambda f: f.__name__)
def test_round_trip(tmp_path, build):
    """load -> dump -> load gives an equal model and an equal MissionSpec."""
    src = write(tmp_path / "m.yaml", build())
    model = load_mission_file(src)
    again = parse_mission_text(mission_to_yaml(model), str(tmp_path / "again.yaml"))
    assert again == model
    assert to_spec(again, str(src)) == to_spec(model, str(src))
    # and the dumped text loads from disk too
    out = tmp_path / "dumped.yaml"
    out.write_text(mission_to_yaml(model), encoding="utf-8")
    assert load_mission(out) == to_spec(model, str(out))


@pytest.mark.parametrize("path", sorted(EXAMPLE.parent.glob("*.yaml")), ids=lambda p: p.name)
def test_every_example_validates_and_round_trips(path):
    model = load_mission_file(path)
    assert parse_mission_text(mission_to_yaml(model), str(path)) == model
    assert path.name in (EXAMPLE.parent / "README.md").read_text(), "list it in examples/README.md"


def test_example_round_trip(tmp_path):
    model = load_mission_file(EXAMPLE)
    assert parse_mission_text(mission_to_yaml(model)) == model
    spec = load_mission(EXAMPLE)
    assert [v.id for v in spec.vehicles] == ["a", "b", "c", "d"]
    assert {v.link for v in spec.vehicles} == {f"udpout:127.0.0.1:{p}" for p in range(14561, 14565)}
    assert spec.task["type"] == "rigid_formation"


def test_si_conversion(tmp_path):
    d = rigid()
    d["vehicles"][1]["initial"]["heading_deg"] = 90.0
    d["vehicles"][1]["envelope"] = {"bank_max_deg": 30.0, "v_max_mps": 50.0}
    spec = load_mission(write(tmp_path / "m.yaml", d))
    v0, v1 = spec.vehicles[0], spec.vehicles[1]
    assert v1.initial.heading_rad == pytest.approx(math.pi / 2)
    assert v0.initial.heading_rad == 0.0
    assert v0.envelope == AIRFRAMES["c172p"].envelope
    # overrides replace only what they name; the rest is the airframe default
    assert v1.envelope.bank_max_rad == pytest.approx(math.radians(30.0))
    assert v1.envelope.v_max_mps == 50.0
    assert v1.envelope.v_min_mps == AIRFRAMES["c172p"].envelope.v_min_mps
    assert spec.origin == {"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 500.0}
    assert spec.wind is None
    assert spec.task["offsets"]["b"] == {"forward_m": -50.0, "right_m": -50.0}


def test_radar_phantom_si(tmp_path):
    spec = load_mission(write(tmp_path / "r.yaml", radar()))
    ph = spec.task["phantom"]
    assert ph["heading_rad"] == pytest.approx(math.pi / 4)
    assert "heading_deg" not in ph
    assert isinstance(ph["envelope"], Envelope)
    assert ph["envelope"].bank_max_rad == pytest.approx(math.radians(60))
    assert ph["envelope"].v_stall_mps == 0.0
    assert len(spec.task["radars"]) == len(spec.vehicles) == 3
    assert spec.wind is not None and spec.wind.east_mps == 3.0


def test_custom_envelope(tmp_path):
    d = rigid({"a": (0.0, 0.0)})
    d["vehicles"][0]["airframe"] = "custom"
    d["vehicles"][0]["envelope"] = {
        "v_stall_mps": 15.0,
        "v_min_mps": 20.0,
        "v_max_mps": 45.0,
        "bank_max_deg": 40.0,
        "r_min_m": 120.0,
        "accel_max_mps2": 1.0,
        "turn_accel_max_rps2": 0.05,
    }
    env = load_mission(write(tmp_path / "c.yaml", d)).vehicles[0].envelope
    assert env.r_min_m == 120.0
    assert env.stall_margin == 1.2 and env.climb_rate_max_mps == 5.0  # documented defaults


def test_signing_key_relative_to_mission_file(tmp_path, monkeypatch):
    (tmp_path / "m" / "keys").mkdir(parents=True)
    key = tmp_path / "m" / "keys" / "a.key"
    key.write_bytes(os.urandom(32))
    d = rigid({"a": (0.0, 0.0)})
    d["vehicles"][0]["signing_key_file"] = "keys/a.key"
    src = write(tmp_path / "m" / "mission.yaml", d)
    monkeypatch.chdir(tmp_path)  # a different working directory must not matter
    spec = load_mission(os.path.relpath(src, tmp_path))
    assert spec.vehicles[0].signing_key_file == str(key.resolve())
    key.unlink()
    with pytest.raises(InputError) as e:
        load_mission(src)
    assert "vehicles.0.signing_key_file" in str(e.value)


def test_resolve_airframe():
    assert resolve_airframe("c172p") is AIRFRAMES["c172p"]
    assert resolve_airframe("J3Cub").envelope.v_stall_mps > 0
    with pytest.raises(KeyError, match="c172p"):
        resolve_airframe("c17")


def test_all_problems_reported_at_once(tmp_path):
    d = rigid()
    d["vehicles"][0]["sysid"] = 0
    d["vehicles"][1]["airframe"] = "nope"
    d["vehicles"][2]["envelope"] = {"r_min_m": -1.0}
    d["mission"]["cruise_mps"] = -3.0
    with pytest.raises(InputError) as e:
        load_mission(write(tmp_path / "m.yaml", d))
    fields = [p.field for p in e.value.problems]
    assert fields == [
        "vehicles.0.sysid",
        "vehicles.1.airframe",
        "vehicles.2.envelope.r_min_m",
        "mission.cruise_mps",
    ]
    assert all(p.line > 0 for p in e.value.problems)


def test_wind_and_turbulence(tmp_path):
    d = rigid({"a": (0.0, 0.0)})
    d["wind"] = {"north_mps": -2.0, "east_mps": 3.0, "turbulence": {"sigma_mps": 1.5}}
    spec = load_mission(write(tmp_path / "w.yaml", d))
    assert spec.wind is not None
    assert (spec.wind.north_mps, spec.wind.east_mps) == (-2.0, 3.0)
    assert spec.wind.turbulence == {"sigma_mps": 1.5}  # unset keys: the simulator's defaults
    d["wind"] = {"east_mps": 1.0}
    assert load_mission(write(tmp_path / "w.yaml", d)).wind.turbulence == {}
    d["wind"]["turbulence"] = {"sigma": 1.0}
    with pytest.raises(InputError, match=r"wind\.turbulence\.sigma: unknown key"):
        load_mission(write(tmp_path / "w.yaml", d))


def test_mission_types_are_the_planner_registrys():
    """Every type the schema accepts can be planned, and every plannable type can be written
    in a mission file: the task registry and the planner registry name the same types."""
    from mission.schema import MISSION_TYPES
    from planner.engine.registry import known_types

    assert len(set(MISSION_TYPES)) == len(MISSION_TYPES)
    no_planner = sorted(set(MISSION_TYPES) - set(known_types()))
    no_task = sorted(set(known_types()) - set(MISSION_TYPES))
    assert no_planner == [], f"mission types without a planner: {no_planner}"
    assert no_task == [], f"planner types without a mission task module: {no_task}"


def test_one_task_module_per_mission_type():
    """Each registered type is the ``type`` literal of its model, which lives in
    ``mission/tasks/<type>.py``; the schema's union and known types are the registry's."""
    from typing import get_args

    from mission.schema import MISSION_TYPES, MissionFile
    from mission.tasks import TASKS

    assert tuple(TASKS) == MISSION_TYPES
    for kind, task in TASKS.items():
        assert task.type_name() == kind
        assert task.__module__ == f"mission.tasks.{kind}"
    union = MissionFile.model_fields["mission"].annotation
    assert set(get_args(union)) == set(TASKS.values())
