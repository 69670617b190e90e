"""config/graph.yaml and config/gains/*.yaml hold values only: every key is a declared parameter
of its node's schema, every value passes that schema's range, and the gains are the thesis'."""

from __future__ import annotations

from pathlib import Path

import pytest
from flexlink_bringup.graph import (
    GraphOptions,
    _key_matches,
    config_path,
    graph_environment,
    load_params_file,
    params_for,
)
from flexlink_control.controller_node import CONTROLLER_PARAMS
from flexlink_sim.amplifier import effective_drive
from flexlink_sim.amplifier_node import AMPLIFIER_PARAMS
from flexlink_sim.plant_node import PLANT_PARAMS
from graph_harness import ROOT

from flexlink_ros import ParamSpec

SCHEMAS: dict[str, tuple[ParamSpec, ...]] = {
    "/flexlink/plant": PLANT_PARAMS,
    "/flexlink/amplifier": AMPLIFIER_PARAMS,
    "/flexlink/controller": CONTROLLER_PARAMS,
}
BUILTIN = {"use_sim_time"}


def _check_against_schema(path: Path) -> None:
    """Every key is a parameter of the node it names (of one at least under a wildcard, as ROS
    gives a node only the wildcard values it declares) and passes that node's schema."""
    for node, values in load_params_file(path).items():
        targets = [k for k in SCHEMAS if _key_matches(node, k)]
        assert targets, f"{path.name}: {node!r} names no graph node"
        for key in values:
            owners = [t for t in targets if any(s.name == key for s in SCHEMAS[t])]
            assert key in BUILTIN or owners, f"{path.name}: {node} has no parameter {key!r}"
            if "*" not in node:
                assert key in BUILTIN or owners == targets
        for target in targets:
            specs = {s.name: s for s in SCHEMAS[target]}
            for key, value in values.items():
                if key in BUILTIN or key not in specs:
                    continue
                reason = specs[key].check(value)
                assert reason is None, f"{path.name}: {reason}"
                assert type(value) is type(specs[key].default), (
                    f"{path.name}: {key}={value!r} is not a {type(specs[key].default).__name__}"
                )


def test_graph_yaml_keys_and_values_match_the_schemas() -> None:
    path = ROOT / "config" / "graph.yaml"
    _check_against_schema(path)
    data = load_params_file(path)
    assert set(data) == {*SCHEMAS, "/flexlink/**"}  # graph-wide values under the wildcard
    # one value for one thing: the plant's drive is the amplifier's (its former name mode unset)
    for key in ("preset", "sample_rate_hz", "diagnostics_period_s", "drive"):
        assert [node for node, values in data.items() if key in values] == ["/flexlink/**"]
    assert "mode" not in data["/flexlink/amplifier"]


@pytest.mark.parametrize(
    ("name", "gains"),
    [("thesis_ga", (17.9569, 3.9904, 1.2505)), ("thesis_bfo", (17.3955, 1.8010, 17.6588))],
)
def test_gains_files_are_the_thesis_values(name: str, gains: tuple[float, float, float]) -> None:
    path = ROOT / "config" / "gains" / f"{name}.yaml"
    _check_against_schema(path)
    got = params_for([ROOT / "config" / "graph.yaml", path], "controller")
    assert (got["kp"], got["kd"], got["kf"]) == gains


def test_every_gains_file_fits_the_controller_schema() -> None:
    files = sorted((ROOT / "config" / "gains").glob("*.yaml"))
    assert len(files) >= 2
    for path in files:
        _check_against_schema(path)


def test_wildcard_node_keys_match_like_ros() -> None:
    assert _key_matches("/**", "/flexlink/controller")
    assert _key_matches("/flexlink/controller", "/flexlink/controller")
    assert _key_matches("/*/controller", "/flexlink/controller")
    assert not _key_matches("/flexlink/plant", "/flexlink/controller")
    assert not _key_matches("/other/controller", "/flexlink/controller")


def test_bad_options_are_named() -> None:
    with pytest.raises(ValueError, match="'fast'"):
        GraphOptions(mode="fast").validate()
    with pytest.raises(ValueError, match="robot"):
        GraphOptions(plant="robot").validate()
    with pytest.raises(ValueError, match=r"nope\.yaml"):
        GraphOptions(gains=Path("nope.yaml")).validate()


def test_graph_environment_sets_the_fastdds_profile_unless_the_user_chose_one() -> None:
    profile = str(config_path("fastdds.xml"))
    base = {"PATH": "/usr/bin", "ROS_DOMAIN_ID": "7"}
    assert graph_environment(base) == {**base, "FASTRTPS_DEFAULT_PROFILES_FILE": profile}
    for rmw in ("rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp"):
        env = graph_environment({**base, "RMW_IMPLEMENTATION": rmw})
        assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == profile
    for own in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        mine = {**base, own: "/home/me/dds.xml"}
        assert graph_environment(mine) == mine
    cyclone = {**base, "RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}
    assert graph_environment(cyclone) == cyclone
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in base  # the input is not changed


def test_the_fastdds_profile_sizes_the_shared_memory_transport() -> None:
    import xml.etree.ElementTree as ET  # noqa: PLC0415

    ns = {"p": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    root = ET.parse(config_path("fastdds.xml")).getroot()
    shm = [d for d in root.iterfind(".//p:transport_descriptor", ns)
           if d.findtext("p:type", namespaces=ns) == "SHM"]  # fmt: skip
    assert len(shm) == 1
    assert int(shm[0].findtext("p:port_queue_capacity", namespaces=ns) or 0) >= 8192
    assert int(shm[0].findtext("p:segment_size", namespaces=ns) or 0) >= 4 << 20
    participant = root.find(".//p:participant", ns)
    assert participant is not None and participant.get("is_default_profile") == "true"
    used = [t.text for t in participant.iterfind(".//p:userTransports/p:transport_id", ns)]
    types = {d.findtext("p:transport_id", namespaces=ns): d.findtext("p:type", namespaces=ns)
             for d in root.iterfind(".//p:transport_descriptor", ns)}  # fmt: skip
    # the transports of Fast DDS's own default
    assert sorted(str(types[t]) for t in used if t) == ["SHM", "UDPv4"]


def test_the_amplifiers_former_parameter_name_mode_still_chooses_its_drive() -> None:
    """``drive`` is the plant's name; ``mode`` (deprecated) wins when set, with a warning."""
    assert effective_drive("current", "") == ("current", None)
    assert effective_drive("voltage", "") == ("voltage", None)
    drive, warning = effective_drive("current", "voltage")
    assert drive == "voltage" and warning is not None
    assert "drive:=voltage" in warning and "'current'" in warning  # names the conflict
    drive, warning = effective_drive("voltage", "voltage")
    assert drive == "voltage" and warning is not None and "conflict" not in warning
    with pytest.raises(ValueError, match="'torque'"):
        effective_drive("current", "torque")
