"""ArduPlane's parameter table (name, MAV_PARAM_TYPE, value), as the real autopilot reports it.

``sim/data/arduplane_params.json`` is a dump of the real ArduPlane SITL binary (see
:mod:`sim.arduplane`): every PARAM_VALUE answered to one PARAM_REQUEST_LIST, in the autopilot's
own index order, with the type the autopilot reports (INT8 2, INT16 4, INT32 6, REAL32 9) and
the value it reported right after boot with ArduPilot's ``plane.parm`` defaults.  Our SITL
(:class:`sim.personality.ArduPlane`) serves this table, overriding the mission-specific entries;
a GCS therefore sees the real names, count, order and types (MAVSDK's ``get_param_int`` /
``get_param_float`` fail with WRONG_TYPE exactly where they fail on the real autopilot).

Regenerate the file with the real binary present (about half a minute)::

    python -m sim.arduplane_params [--out sim/data/arduplane_params.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from sim.atomic import write_text

DATA_FILE = Path(__file__).resolve().parent / "data" / "arduplane_params.json"
SCHEMA = "skyform.arduplane-params/1"


@dataclass(frozen=True)
class ParamSpec:
    """One autopilot parameter.

    Attributes:
        name: parameter id (at most 16 characters).
        ptype: MAV_PARAM_TYPE the autopilot reports (2 INT8, 4 INT16, 6 INT32, 9 REAL32).
        value: value reported after boot (float32 as a Python float).
    """

    name: str
    ptype: int
    value: float


@lru_cache(maxsize=4)
def load_table(path: str | None = None) -> tuple[ParamSpec, ...]:
    """The dumped table in the autopilot's index order (cached; default :data:`DATA_FILE`).

    Raises:
        ValueError: the file is not a ``skyform.arduplane-params/1`` table.
    """
    with open(path or DATA_FILE, encoding="utf-8") as fh:
        doc = json.load(fh)
    if doc.get("schema") != SCHEMA:
        raise ValueError(f"{path or DATA_FILE}: not a {SCHEMA} parameter table")
    return tuple(ParamSpec(str(n), int(t), float(v)) for n, t, v in doc["params"])


def dump_params(sitl: object, timeout_s: float = 60.0) -> list[ParamSpec]:
    """Every parameter of a running :class:`sim.arduplane.ArduPlaneSitl`, in index order.

    One PARAM_REQUEST_LIST on the control channel, then PARAM_REQUEST_READ by index for any
    index the stream missed (UDP may drop a few).

    Raises:
        RuntimeError: the autopilot did not report every parameter within ``timeout_s``.
    """
    c = sitl.control  # type: ignore[attr-defined]
    sysid = sitl.sysid  # type: ignore[attr-defined]
    c.mav.param_request_list_send(sysid, 1)
    got: dict[int, ParamSpec] = {}
    total: int | None = None
    end = time.monotonic() + timeout_s
    quiet_since = time.monotonic()
    while time.monotonic() < end:
        m = c.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if m is None:
            if total is not None and len(got) >= total:
                break
            if total is not None and time.monotonic() - quiet_since > 2.0:
                for i in [i for i in range(total) if i not in got][:50]:
                    c.mav.param_request_read_send(sysid, 1, b"", i)
                quiet_since = time.monotonic()
            continue
        quiet_since = time.monotonic()
        total = int(m.param_count)
        if 0 <= m.param_index < total:  # 65535: an unsolicited notification of a change
            got[int(m.param_index)] = ParamSpec(m.param_id, int(m.param_type), float(m.param_value))
    if total is None or len(got) < total:
        raise RuntimeError(f"got {len(got)} of {total} parameters within {timeout_s:g} s")
    return [got[i] for i in range(total)]


def firmware_banner(sitl: object, timeout_s: float = 10.0) -> str:
    """The autopilot's version line (MAV_CMD_DO_SEND_BANNER), e.g. ``ArduPlane V4.7.0-dev``."""
    c = sitl.control  # type: ignore[attr-defined]
    c.mav.command_long_send(sitl.sysid, 1, 42428, 0, 0, 0, 0, 0, 0, 0, 0)  # type: ignore[attr-defined]
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        m = c.recv_match(type="STATUSTEXT", blocking=True, timeout=0.5)
        if m is not None and m.text.startswith("ArduPlane"):
            return str(m.text)
    return "ArduPlane (banner not received)"


def write_table(specs: list[ParamSpec], path: Path, firmware: str) -> None:
    """Write the table as JSON (temp file and rename, like every writer in the project)."""
    doc = {
        "schema": SCHEMA,
        "firmware": firmware,
        "produced": time.strftime("%Y-%m-%d", time.gmtime()),
        "note": (
            "Produced by `python -m sim.arduplane_params`: the real ArduPlane SITL binary "
            "(--model plane, --defaults plane.parm, --sysid 1, --speedup 1) answered one "
            "PARAM_REQUEST_LIST on a pymavlink link right after boot; missing indices were "
            "read by index. Each entry is [name, MAV_PARAM_TYPE as reported (2 INT8, 4 INT16, "
            "6 INT32, 9 REAL32), value as reported (float32)], in the autopilot's index order. "
            "Boot-time calibrations (BARO*_GND_PRESS, ARSPD_OFFSET, STAT_*) are whatever that "
            "boot measured. Served by sim.personality.ArduPlane with mission-specific overrides."
        ),
        "count": len(specs),
        "params": [[s.name, s.ptype, s.value] for s in specs],
    }
    # one parameter per line: the file is read by people too
    rows = [json.dumps(r) for r in doc["params"]]  # type: ignore[union-attr]
    head = "".join(
        f"  {json.dumps(k)}: {json.dumps(v)},\n" for k, v in doc.items() if k != "params"
    )
    write_text(
        path, "{\n" + head + '  "params": [\n' + ",\n".join(f"    {r}" for r in rows) + "\n  ]\n}\n"
    )


def main(argv: list[str] | None = None) -> int:
    """Dump the real binary's table into ``--out`` (exit 2 when the binary is absent)."""
    from sim.arduplane import MISSING_REASON, ArduPlaneSitl, Home, find_arduplane

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=DATA_FILE, help="output JSON file")
    args = ap.parse_args(argv)
    if find_arduplane() is None:
        print(MISSING_REASON, file=sys.stderr)
        return 2
    sitl = ArduPlaneSitl(1, Home(46.9125, 7.4990, 510.0, 0.0), speedup=1.0).start()
    try:
        time.sleep(2.0)  # let the boot-time parameter notifications pass
        sitl.drain()
        firmware = firmware_banner(sitl)
        specs = dump_params(sitl)
    finally:
        sitl.stop()
    write_table(specs, args.out, firmware)
    print(f"{args.out}: {len(specs)} parameters of {firmware}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
