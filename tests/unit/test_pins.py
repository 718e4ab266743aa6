"""An open run's pinned sessions (swarm/security/pins.py; docs/security.md, "Open runs: pinned
sessions"): the ids made, the file written for the owner only, and a bad file refused naming
its field."""

from __future__ import annotations

import json
import stat
from pathlib import Path

import pytest

from swarm.security.pins import (
    ZID_HEX_DIGITS,
    Pin,
    PinError,
    make_pins,
    new_zid,
    read_pins,
    roster_of,
    write_pins,
    zid_of,
)
from swarm.transport.zenoh_bus import ZenohOptions


def test_each_process_gets_an_id_of_its_own() -> None:
    pins = make_pins({"agents-1-2": (1, 2), "agent-3": (3,)})
    assert set(pins) == {"world", "recorder", "launcher", "agents-1-2", "agent-3"}
    zids = [pin.zid for pin in pins.values()]
    assert len(set(zids)) == len(zids)
    assert all(len(z) == ZID_HEX_DIGITS and z[0] != "0" for z in zids)
    assert roster_of(pins) == {"agents-1-2": (1, 2), "agent-3": (3,)}
    assert len({new_zid() for _ in range(200)}) == 200
    with pytest.raises(PinError, match="not an agent role"):
        make_pins({"world": (1,)})


def test_the_file_is_the_owners_and_reads_back(tmp_path: Path) -> None:
    pins = make_pins({"agent-1": (1,)})
    path = write_pins(tmp_path, pins)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert read_pins(path) == pins
    assert zid_of(pins, "agent-1") == pins["agent-1"].zid
    with pytest.raises(PinError, match="no pin for role 'agent-2'"):
        zid_of(pins, "agent-2")
    with pytest.raises(FileExistsError):  # never over an existing file
        write_pins(tmp_path, pins)


GOOD = "1" + "0" * (ZID_HEX_DIGITS - 1)


@pytest.mark.parametrize(
    ("content", "says"),
    [
        ("not json", "not a pins file"),
        ([], "not a pins file"),
        ({"admin": {"zid": GOOD, "agents": []}}, "unknown role 'admin'"),
        ({"world": {"zid": GOOD}}, "exactly 'zid' and 'agents'"),
        ({"world": {"zid": "0" + GOOD[1:], "agents": []}}, "'world'.zid"),
        ({"world": {"zid": GOOD.upper() + "A", "agents": []}}, "'world'.zid"),
        ({"world": {"zid": GOOD, "agents": [1]}}, "'world'.agents"),
        ({"agent-1": {"zid": GOOD, "agents": []}}, "'agent-1'.agents"),
        ({"agent-1": {"zid": GOOD, "agents": [True]}}, "'agent-1'.agents"),
        (
            {"world": {"zid": GOOD, "agents": []}, "recorder": {"zid": GOOD, "agents": []}},
            "two roles share one zid",
        ),
    ],
)
def test_a_bad_pins_file_is_refused_naming_the_field(
    tmp_path: Path, content: object, says: str
) -> None:
    path = tmp_path / "pins.json"
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    with pytest.raises(PinError, match=says.replace("(", r"\(")):
        read_pins(path)


def test_a_session_takes_its_pin_and_pinned_rules_need_no_tls() -> None:
    pin = Pin(new_zid())
    settings = {"enabled": True, "subjects": [{"id": "zid-world", "zids": [pin.zid]}]}
    options = ZenohOptions(mode="router", listen=("tcp/127.0.0.1:0",), access_control=settings)
    config = ZenohOptions(zid=pin.zid).to_config()
    assert json.loads(config.get_json("id")) == pin.zid
    assert options.access_control is settings
    named = {"enabled": True, "subjects": [{"id": "cn-world", "cert_common_names": ["world"]}]}
    with pytest.raises(ValueError, match="names certificates: it needs tls"):
        ZenohOptions(mode="router", listen=("tcp/127.0.0.1:0",), access_control=named)
