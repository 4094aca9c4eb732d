"""Every long-running command takes the same Zenoh flags; the ones that start several parts hand them on."""

from __future__ import annotations

import pytest

from arena.cli import build_parser
from arena.demo import zenoh_flags

LONG_RUNNING = [["demo"], ["reproduce"], ["serve"], ["sim", "robot"], ["sim", "camera"], ["agent", "run"],
                ["tracker", "run"], ["foxglove"]]


@pytest.mark.parametrize("command", LONG_RUNNING, ids=" ".join)
def test_every_long_running_command_takes_all_zenoh_flags(command):
    parser = build_parser()
    required = {"agent": ["--model", "m"], "tracker": ["--world", "stage1", "--camera", "c.yaml"],
                "sim": ["--robot", "0=tb3_1"] if command[-1] == "camera" else []}.get(command[0], [])
    args, _ = parser.parse_known_args([*command, *required, "--connect", "tcp/10.0.0.1:7447", "--listen",
                                       "tcp/0.0.0.0:7448", "--mode", "client", "--zenoh-config", "z.json5"])
    assert (args.connect, args.listen, args.mode, args.zenoh_config) == (
        ["tcp/10.0.0.1:7447"], ["tcp/0.0.0.0:7448"], "client", "z.json5")


def test_demo_hands_every_flag_on_and_the_listen_endpoint_to_the_service_alone():
    args = build_parser().parse_args(["demo", "--connect", "tcp/10.0.0.1:7447", "--listen", "tcp/0.0.0.0:7448",
                                      "--mode", "client", "--zenoh-config", "z.json5"])
    every_part, service_only = zenoh_flags(args)
    assert every_part == ["--connect", "tcp/10.0.0.1:7447", "--mode", "client", "--zenoh-config", "z.json5"]
    assert service_only == ["--listen", "tcp/0.0.0.0:7448"]
