"""The one mission configuration (hil_bridge/scenarios/config.py): checked once, parsed once, one flag map."""
import pytest

from firmware_py.params import PARAMS
from firmware_py.targets.registry import TARGETS, Target
from hil_bridge import cli
from hil_bridge.nodes.common import NodeConfig, config_from_args
from hil_bridge.scenarios.config import MissionConfig, flag_params


def test_the_flag_map_is_the_parameter_tables_flag_column():
    assert {f: d.name for f, d in flag_params().items()} == {
        "--kx": "PF_KX", "--ky": "PF_KY", "--kpsi": "PF_KPSI", "--kz": "PF_KZ", "--look-ahead": "PF_R0"}
    assert [d for d in PARAMS if d.flag] == list(flag_params().values())


@pytest.mark.parametrize("kw, words", [
    ({"ts": 2.0}, "--ts"), ({"duration": -1.0}, "--duration"), ({"ts": 1e-4, "duration": 1e3}, "ticks"),
    ({"target": "f16"}, "target"), ({"target": "fx7"}, "word length"), ({"mission": "loiter"}, "mission"),
    ({"sync": "realtime"}, "--sync realtime needs"), ({"can_frames": "fd"}, "--can-frames need --link can"),
    ({"link": "mavlink", "can_auth": "k.key"}, "--can-auth needs"), ({"params": {"PF_KX": 9.0}}, "PF_KX"),
    ({"mavlink": "bogus"}, "--mavlink"), ({"link": "serial"}, "--link")])
def test_a_bad_value_is_one_line_naming_it(kw, words):
    with pytest.raises(ValueError) as exc:
        MissionConfig(**kw)
    msg = str(exc.value)
    assert words in msg and "\n" not in msg, msg


def test_target_is_parsed_once_into_the_registry_record():
    cfg = MissionConfig(target="c-fx32")
    assert cfg.target is TARGETS["c-fx32"] and isinstance(cfg.target, Target)
    assert MissionConfig(target=cfg.target).target is cfg.target
    assert str(MissionConfig(target="fx12").target) == "fx12"


def test_the_cli_builds_the_same_configuration_for_the_mission_and_the_nodes(tmp_path):
    parser = cli._build_parser()
    args = parser.parse_args(["mission", "schedule", "--kx", "0.7", "--look-ahead", "6", "--target", "fx32",
                              "--link", "can", "--ts", "0.05", "--duration", "20", "--mavlink", "none"])
    assert isinstance(args.target, Target)          # the converter returns the registry record
    cfg = MissionConfig.from_args(args)
    assert (cfg.mission, cfg.link, cfg.ts, cfg.ticks, cfg.target.name) == ("schedule", "can", 0.05, 401, "fx32")
    assert cfg.params == {"PF_KX": 0.7, "PF_R0": 6.0} and cfg.gcs is None
    fw = parser.parse_args(["firmware", "schedule", "--param", "PF_KX=0.7", "--param", "PF_R0=6", "--target", "fx32",
                            "--ts", "0.05", "--duration", "20", "--mavlink", "none", "--out", str(tmp_path)])
    node = config_from_args(fw, "firmware")
    assert node.run == cfg and node.ts == 0.05 and node.target is cfg.target and node.can_frames == "fd"


def test_node_config_takes_mission_and_node_fields_by_name():
    c = NodeConfig(ts=0.02, sync="realtime", time_scale=2.0, lost_ticks=5)
    assert c.run.ts == 0.02 and c.lost_ticks == 5 and c.link == "can" and c.ticks == c.run.ticks
    assert NodeConfig(link="mavlink", can_frames="classic").run.can_frames is None   # off CAN: ignored
    with pytest.raises(ValueError, match="lost-ticks"):
        NodeConfig(lost_ticks=2).validate()
