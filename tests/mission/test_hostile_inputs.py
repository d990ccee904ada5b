"""Hostile files and CLI edges (issue 12): every bad input is a clean exit 2, no check lies.

Each test runs the real CLI (``python -m mission``) in a subprocess on real files in a temporary
folder and checks the exit code, that stderr is one located line per problem naming the file and
field (never a traceback), and that no output file was left behind.
"""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from _missions import BASE_YAML

ROOT = Path(__file__).resolve().parents[2]
#: a short mission (dt 0.5 s): plans in about a second
FAST = BASE_YAML.replace("dt_s: 0.1", "dt_s: 0.5")


def cli(
    *args: str, cwd: Path, umask: int | None = None, timeout: float = 300
) -> subprocess.CompletedProcess[str]:
    """Run ``python -m mission ARGS`` in ``cwd``."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}

    def pre() -> None:
        if umask is not None:
            os.umask(umask)

    return subprocess.run(
        [sys.executable, "-m", "mission", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        preexec_fn=pre,
        stdin=subprocess.DEVNULL,
    )


def bad_input(res: subprocess.CompletedProcess[str], *needles: str, lines: int = 1) -> str:
    """Assert exit 2, no traceback, ``lines`` stderr lines containing every needle."""
    err = res.stderr
    assert "Traceback" not in err, err
    assert res.returncode == 2, (res.returncode, err, res.stdout)
    got = [ln for ln in err.splitlines() if ln.strip()]
    assert len(got) == lines, got
    for n in needles:
        assert n in err, (n, err)
    return err


def write(tmp: Path, name: str, text: str) -> Path:
    p = tmp / name
    p.write_text(text, encoding="utf-8")
    return p


def listing(d: Path) -> set[str]:
    return {str(p.relative_to(d)) for p in d.rglob("*")}


# --- the CLI never prints a traceback ----------------------------------------------------------


def test_unexpected_exception_is_internal_error_exit_3(capsys: pytest.CaptureFixture[str]) -> None:
    import argparse

    from mission import cli

    def boom(_args: argparse.Namespace) -> int:
        raise RuntimeError("a bug\nover two lines")

    parser = cli.build_parser(("validate",))
    args = parser.parse_args(["validate", "x.yaml"])
    args.func = boom
    real = cli.build_parser

    class _P:
        def parse_args(self, _argv: list[str]) -> argparse.Namespace:
            return args

    cli.build_parser = lambda verbs=cli.VERBS: _P()  # type: ignore[assignment,misc]
    try:
        rc = cli.main(["validate", "x.yaml"])
    finally:
        cli.build_parser = real
    err = capsys.readouterr().err
    assert rc == 3
    head = "skyform validate: internal error (a bug, not bad input): RuntimeError: a bug over two "
    head += "lines; traceback in "
    assert err.count("\n") == 1 and err.startswith(head), err
    trace = Path(err.strip().removeprefix(head))
    assert trace.is_file() and "RuntimeError: a bug\nover two lines" in trace.read_text()
    trace.unlink()


# --- inputs that are not regular files ---------------------------------------------------------


@pytest.mark.parametrize("verb", ["validate", "verify"])
def test_fifo_input_is_refused_not_waited_on(tmp_path: Path, verb: str) -> None:
    fifo = tmp_path / ("in.json" if verb == "verify" else "in.yaml")
    os.mkfifo(fifo)
    res = cli(verb, str(fifo), cwd=tmp_path, timeout=60)  # before: blocked forever
    bad_input(res, str(fifo), "FIFO", "not a regular file")


def test_device_input_is_refused(tmp_path: Path) -> None:
    res = cli("validate", "/dev/zero", cwd=tmp_path, timeout=60)
    bad_input(res, "/dev/zero", "character device")


# --- YAML 1.1 number forms ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("written", "kind"),
    [
        ("017", "leading-zero octal"),
        ("2:30", "base-60"),
        ("0x1F", "hexadecimal"),
        ("0b101", "binary"),
        ("1_000", "digit separators"),
    ],
)
def test_yaml11_number_forms_are_refused(tmp_path: Path, written: str, kind: str) -> None:
    text = FAST.replace("- {north_m: 2000, east_m: 0}", f"- {{north_m: 2000, east_m: {written}}}")
    p = write(tmp_path, "m.yaml", text)
    line = text[: text.index(written)].count("\n") + 1
    res = cli("validate", str(p), cwd=tmp_path)
    bad_input(res, f"m.yaml:{line}:", "mission.waypoints.0.east_m", repr(written), kind)


def test_yaml11_forms_in_strings_and_plain_decimals_are_fine(tmp_path: Path) -> None:
    text = FAST.replace("name: formation_c172p_4", 'name: "017"').replace(
        "- {north_m: 2000, east_m: 0}", "- {north_m: 2000, east_m: 0.0}"
    )
    p = write(tmp_path, "m.yaml", text)
    res = cli("validate", str(p), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "mission '017'" in res.stdout


def test_yes_no_booleans_are_refused(tmp_path: Path) -> None:
    text = FAST.replace("name: formation_c172p_4", "name: formation\nextra_flag: yes")
    p = write(tmp_path, "m.yaml", text)
    res = cli("validate", str(p), cwd=tmp_path)
    err = res.stderr
    assert res.returncode == 2 and "Traceback" not in err
    assert "extra_flag: 'yes' is a YAML 1.1 boolean" in err


# --- output paths are checked before any work ---------------------------------------------------


@pytest.mark.parametrize(
    ("out", "needle"),
    [
        (["-o", "x.json", "--plot", "x.bmp"], "x.bmp: --plot: image format 'bmp' is not supported"),
        (["-o", "adir"], "adir: -o: is a directory"),
        (["-o", "/proc/x.json"], "/proc/x.json: -o: cannot create files in /proc"),
        (["-o", "k" * 300 + ".json"], "-o: a file name in the path is longer than 255 bytes"),
        # a FIFO here, never /dev/null: a regression (rename over it) would replace the device
        (["-o", "afifo"], "afifo: -o: exists and is not a regular file"),
        (["-o", "afile/x.json"], "-o: afile is not a directory"),
        (["-o", "same.png", "--plot", "same.png"], "--plot: is the same file as -o"),
    ],
)
def test_plan_outputs_checked_before_planning(tmp_path: Path, out: list[str], needle: str) -> None:
    m = write(tmp_path, "m.yaml", FAST)
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("x")
    os.mkfifo(tmp_path / "afifo")
    before = listing(tmp_path)
    res = cli("plan", str(m), *out, cwd=tmp_path)
    bad_input(res, needle)
    assert res.stdout == ""  # nothing planned
    assert listing(tmp_path) == before  # x.json not written, no temp file left


@pytest.mark.parametrize(("umask", "mode"), [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_plan_outputs_honour_the_umask(tmp_path: Path, umask: int, mode: int) -> None:
    m = write(tmp_path, "m.yaml", FAST)
    res = cli("plan", str(m), "-o", "p.json", "--plot", "p.png", cwd=tmp_path, umask=umask)
    assert res.returncode == 0, res.stderr
    for f in ("p.json", "p.png"):
        assert stat.S_IMODE((tmp_path / f).stat().st_mode) == mode, f


# --- mission fields that end up in paths, sockets and keys --------------------------------------


@pytest.mark.parametrize("name", ["../../escaped", "form\\0x", "a/b", ".hidden", "x" * 129])
def test_unsafe_mission_names_are_refused(tmp_path: Path, name: str) -> None:
    text = FAST.replace("name: formation_c172p_4", f'name: "{name}"')
    p = write(tmp_path, "m.yaml", text)
    res = cli("validate", str(p), cwd=tmp_path)
    bad_input(res, "m.yaml:2: name: must be 1-128 characters of A-Z a-z 0-9 . _ -")


@pytest.mark.parametrize("name", ["../../escaped", "nul\\0byte"])
def test_sim_never_writes_outside_out_for_an_escaping_name(tmp_path: Path, name: str) -> None:
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    p = write(work, "m.yaml", FAST.replace("name: formation_c172p_4", f'name: "{name}"'))
    before = listing(tmp_path)
    res = cli("sim", str(p), "--quiet", cwd=work)
    bad_input(res, "name")
    assert listing(tmp_path) == before  # no tmp/escaped, no ./out


def test_a_300_character_signing_key_file_is_bad_input(tmp_path: Path) -> None:
    text = FAST.replace(
        "link: udpout:127.0.0.1:14561",
        "link: udpout:127.0.0.1:14561\n    signing_key_file: " + "k" * 300,
    )
    p = write(tmp_path, "m.yaml", text)
    res = cli("validate", str(p), cwd=tmp_path)
    bad_input(res, "m.yaml:10: vehicles.0.signing_key_file:", "File name too long")


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        (b"not a key\n", "signing key must be 32 raw bytes or 64 hex characters"),
        (b"z" * 64, "signing key must be 32 raw bytes or 64 hex characters"),
    ],
)
def test_sim_with_a_bad_key_fails_before_writing_anything(
    tmp_path: Path, content: bytes, needle: str
) -> None:
    (tmp_path / "a.key").write_bytes(content)
    text = FAST.replace(
        "link: udpout:127.0.0.1:14561", "link: udpout:127.0.0.1:14561\n    signing_key_file: a.key"
    )
    p = write(tmp_path, "m.yaml", text)
    before = listing(tmp_path)
    res = cli("sim", str(p), "--quiet", "--out", "o", cwd=tmp_path)
    bad_input(res, "vehicles.0.signing_key_file", needle)
    assert listing(tmp_path) == before  # no o/plan.json


def test_a_fifo_as_signing_key_is_refused_without_blocking(tmp_path: Path) -> None:
    os.mkfifo(tmp_path / "a.key")
    text = FAST.replace(
        "link: udpout:127.0.0.1:14561", "link: udpout:127.0.0.1:14561\n    signing_key_file: a.key"
    )
    p = write(tmp_path, "m.yaml", text)
    res = cli("validate", str(p), cwd=tmp_path, timeout=60)
    bad_input(res, "vehicles.0.signing_key_file", "not a regular file")


@pytest.mark.parametrize(
    "other",
    ["udpout:127.0.0.1:14561", "udpout:localhost:14561", "udpin:0.0.0.0:14561"],
)
def test_two_vehicles_on_one_link_are_refused(tmp_path: Path, other: str) -> None:
    p = write(tmp_path, "m.yaml", FAST.replace("udpout:127.0.0.1:14562", other))
    res = cli("validate", str(p), cwd=tmp_path)
    bad_input(res, "m.yaml:14: vehicles.1.link:", "'a'", "'b'", "vehicles.0.link", "port 14561")


def test_same_port_on_different_hosts_is_fine(tmp_path: Path) -> None:
    p = write(tmp_path, "m.yaml", FAST.replace("udpout:127.0.0.1:14562", "udpout:10.0.0.2:14561"))
    res = cli("validate", str(p), cwd=tmp_path)
    assert res.returncode == 0, res.stderr


# --- slot spacing: the documented 1 m, in validate and in verify --------------------------------

CLOSE = FAST.replace(
    "c: {forward_m: -50, right_m: 50}", "c: {forward_m: -50, right_m: -49.5}"
).replace("{north_m: -50, east_m: 50, up_m", "{north_m: -50, east_m: -49.5, up_m")


def test_slots_closer_than_1_m_are_refused_by_validate(tmp_path: Path) -> None:
    p = write(tmp_path, "m.yaml", CLOSE)
    res = cli("validate", str(p), cwd=tmp_path)
    bad_input(res, "mission.offsets.c:", "0.5 m from vehicle b", "at least 1 m apart")
    ok = write(tmp_path, "ok.yaml", CLOSE.replace("-49.5", "-49"))  # exactly 1 m: allowed
    assert cli("validate", str(ok), cwd=tmp_path).returncode == 0


def test_verify_refuses_a_plan_whose_slots_are_closer_than_1_m(tmp_path: Path) -> None:
    import json

    ok = write(tmp_path, "ok.yaml", CLOSE.replace("-49.5", "-49"))
    assert cli("plan", str(ok), "-o", "p.json", cwd=tmp_path).returncode == 0
    d = json.loads((tmp_path / "p.json").read_text())
    d["offsets"][0]["offsets"]["c"]["right_m"] = -49.5  # as a planner at 1 cm would have made
    (tmp_path / "bad.json").write_text(json.dumps(d))
    res = cli("verify", "bad.json", cwd=tmp_path)
    assert res.returncode == 1, res.stdout + res.stderr
    assert "slot_spacing" in res.stdout and "VIOLATION" in res.stdout
    good = cli("verify", "p.json", cwd=tmp_path)
    assert good.returncode == 0 and "slot_spacing" in good.stdout


# --- planning limits ----------------------------------------------------------------------------


def test_tiny_turn_acceleration_is_bad_input_not_an_assertion(tmp_path: Path) -> None:
    text = FAST.replace(
        "link: udpout:127.0.0.1:14561",
        "link: udpout:127.0.0.1:14561\n    envelope: {turn_accel_max_rps2: 1.0e-300}",
    )
    p = write(tmp_path, "m.yaml", text)
    res = cli("plan", str(p), "-o", "p.json", cwd=tmp_path)
    bad_input(res, "vehicles.0.envelope.turn_accel_max_rps2", "must be >= 0.001")
    assert not (tmp_path / "p.json").exists()


def test_dt_below_the_documented_floor_is_refused(tmp_path: Path) -> None:
    p = write(tmp_path, "m.yaml", FAST.replace("dt_s: 0.5", "dt_s: 0.01"))
    res = cli("plan", str(p), "-o", "p.json", cwd=tmp_path, timeout=60)  # before: 145 s
    bad_input(res, "mission.dt_s", "0.05")


def test_too_many_planning_steps_are_refused(tmp_path: Path) -> None:
    text = FAST.replace("dt_s: 0.5", "dt_s: 0.05").replace(
        "duration_max_s: 600", "duration_max_s: 86400"
    )
    p = write(tmp_path, "m.yaml", text)
    res = cli("plan", str(p), "-o", "p.json", cwd=tmp_path, timeout=60)
    bad_input(res, "mission.duration_max_s", "1728000 planning steps", "36000")


# --- checks that cannot be applied do not pass --------------------------------------------------


def test_verify_a_radar_plan_without_radars_is_not_compliant(tmp_path: Path) -> None:
    import json

    m = ROOT / "examples" / "radar_deception_c172p_4.yaml"
    assert cli("plan", str(m), "-o", "r.json", cwd=tmp_path).returncode == 0
    assert cli("verify", "r.json", cwd=tmp_path).returncode == 0
    d = json.loads((tmp_path / "r.json").read_text())
    del d["radars"]
    d["vehicles"][1]["east_m"] = [x + 500.0 for x in d["vehicles"][1]["east_m"]]  # off its LOS
    (tmp_path / "bad.json").write_text(json.dumps(d))
    res = cli("verify", "bad.json", cwd=tmp_path)
    assert res.returncode == 1, res.stdout + res.stderr  # before: 0, COMPLIANT
    assert "not applied: the plan has a phantom but no radars block" in res.stdout
    assert res.stdout.strip().splitlines()[-1].startswith("NOT COMPLIANT")
    js = cli("verify", "bad.json", "--json", cwd=tmp_path)
    rep = json.loads(js.stdout)
    assert rep["compliant"] is False
    assert rep["tracks"][0]["mission"]["los"] == {
        "applied": False,
        "not_applied": "the plan has a phantom but no radars block",
        "ok": False,
    }


# --- replay: a flown log, and hostile variants of it --------------------------------------------


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real 30 s ``skyform sim`` flight (UDP loopback), written under umask 027."""
    d = tmp_path_factory.mktemp("flown")
    write(d, "m.yaml", FAST)
    res = cli("sim", "m.yaml", "--quiet", "--duration", "30", "--out", "o", cwd=d, umask=0o027)
    assert res.returncode == 0, res.stderr
    return d / "o"


@pytest.mark.sitl
def test_sim_outputs_and_the_tlog_honour_the_umask(flown: Path) -> None:
    for f in ("flight.tlog", "plan.json", "report.json", "report.png"):
        assert stat.S_IMODE((flown / f).stat().st_mode) == 0o640, f  # before: 0600 but the tlog


def rewrite_tlog(src: Path, dst: Path, edit: object) -> int:
    """Copy a tlog record by record through pymavlink, ``edit(msg)`` returning the message to
    write (re-packed with a fresh CRC) or None to drop it; returns the records written."""
    import struct

    from pymavlink import mavutil
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    conn = mavutil.mavlink_connection(str(src), dialect="ardupilotmega")
    packers: dict[tuple[int, int], mav2.MAVLink] = {}
    n = 0
    with dst.open("wb") as out:
        while (m := conn.recv_match()) is not None:
            if m.get_type() == "BAD_DATA":
                continue
            got = edit(m)  # type: ignore[operator]
            if got is None:
                continue
            key = (m.get_srcSystem(), m.get_srcComponent())
            if key not in packers:
                packers[key] = mav2.MAVLink(None, srcSystem=key[0], srcComponent=key[1])
            frame = got.pack(packers[key])
            out.write(struct.pack(">Q", int(m._timestamp * 1e6)) + frame)
            n += 1
    return n


@pytest.mark.sitl
def test_replay_of_the_flight_with_its_plan_is_compliant(flown: Path) -> None:
    res = cli("replay", "flight.tlog", "--plan", "plan.json", cwd=flown)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "flown compliance: compliant" in res.stdout


@pytest.mark.sitl
@pytest.mark.parametrize(("msg", "attr"), [("VFR_HUD", "airspeed"), ("ATTITUDE", "roll")])
def test_replay_with_nan_telemetry_is_not_compliant(
    flown: Path, tmp_path: Path, msg: str, attr: str
) -> None:
    def nan(m: object) -> object:
        if m.get_type() == msg:  # type: ignore[attr-defined]
            setattr(m, attr, float("nan"))
        return m

    rewrite_tlog(flown / "flight.tlog", tmp_path / "nan.tlog", nan)
    res = cli("replay", "nan.tlog", "--plan", str(flown / "plan.json"), "--json", cwd=tmp_path)
    assert res.returncode == 1, res.stdout + res.stderr  # before: 0, compliant
    import json

    comp = json.loads(res.stdout)["compliance"]
    assert comp["compliant"] is False
    check = "bank" if attr == "roll" else "stall_speed"
    for v in comp["vehicles"].values():
        assert v["checks"][check]["applied"] is False
        assert v["not_applied"][check].startswith("not applied:")
    table = cli("replay", "nan.tlog", "--plan", str(flown / "plan.json"), cwd=tmp_path)
    assert "NOT COMPLIANT (checks not applied)" in table.stdout
    assert f"{check} not applied:" in table.stdout


@pytest.mark.sitl
def test_replay_of_a_log_without_positions_is_not_compliant(flown: Path, tmp_path: Path) -> None:
    n = rewrite_tlog(
        flown / "flight.tlog",
        tmp_path / "nopos.tlog",
        lambda m: None if m.get_type() == "GLOBAL_POSITION_INT" else m,
    )
    assert n > 100
    res = cli("replay", "nopos.tlog", "--plan", str(flown / "plan.json"), cwd=tmp_path)
    assert res.returncode == 1, res.stdout + res.stderr  # before: 0
    assert "no position (GLOBAL_POSITION_INT) in the log" in res.stdout


@pytest.mark.sitl
def test_replay_with_another_missions_plan_is_bad_input(flown: Path, tmp_path: Path) -> None:
    other = ROOT / "examples" / "radar_deception_c172p_4.yaml"
    assert cli("plan", str(other), "-o", "other.json", cwd=tmp_path).returncode == 0
    res = cli("replay", str(flown / "flight.tlog"), "--plan", "other.json", cwd=tmp_path)
    bad_input(res, "other.json: --plan: does not match", "far from its planned position")


@pytest.mark.sitl
def test_replay_with_a_plan_of_other_sysids_is_bad_input(flown: Path, tmp_path: Path) -> None:
    text = FAST
    for k in range(4, 0, -1):
        text = text.replace(f"sysid: {k}\n", f"sysid: {k + 10}\n")
    write(tmp_path, "m.yaml", text)
    assert cli("plan", "m.yaml", "-o", "p.json", cwd=tmp_path).returncode == 0
    res = cli("replay", str(flown / "flight.tlog"), "--plan", "p.json", cwd=tmp_path)
    bad_input(res, "--plan: does not match", "sysids 11, 12, 13, 14", "(sysids 1, 2, 3, 4)")


@pytest.mark.sitl
def test_replay_out_onto_an_existing_file_is_bad_input(flown: Path, tmp_path: Path) -> None:
    (tmp_path / "taken").write_text("keep me")
    res = cli(
        "replay",
        str(flown / "flight.tlog"),
        "--plan",
        str(flown / "plan.json"),
        "--out",
        "taken",
        cwd=tmp_path,
    )
    bad_input(res, "taken: --out: exists and is not a directory")
    assert res.stdout == ""  # nothing analysed
    assert (tmp_path / "taken").read_text() == "keep me"


def test_replay_of_a_fifo_is_refused(tmp_path: Path) -> None:
    os.mkfifo(tmp_path / "f.tlog")
    res = cli("replay", "f.tlog", cwd=tmp_path, timeout=60)
    bad_input(res, "f.tlog: not a regular file")


# --- plan size -----------------------------------------------------------------------------------


def test_an_oversized_plan_is_refused_at_once(tmp_path: Path) -> None:
    from mission.planfile import MAX_PLAN_BYTES

    p = tmp_path / "big.json"
    with p.open("wb") as f:  # a sparse file: cheap to make, 139 MB took 135 s to validate
        f.truncate(MAX_PLAN_BYTES + 1)
    for verb in ("validate", "verify"):
        res = cli(verb, str(p), cwd=tmp_path, timeout=30)
        bad_input(res, "big.json: file is larger than the 32 MiB limit for a plan file")


def test_a_mission_whose_plan_would_be_too_big_is_refused(tmp_path: Path) -> None:
    e = (
        "  - id: e\n    sysid: 5\n    airframe: c172p\n"
        "    initial: {north_m: -150, east_m: 0, up_m: 300, heading_deg: 0, airspeed_mps: 40}\n"
        "    link: udpout:127.0.0.1:14565\n"
    )
    text = (
        FAST.replace("wind:", e + "wind:", 1)
        .replace(
            "    d: {forward_m: -100, right_m: 0}",
            "    d: {forward_m: -100, right_m: 0}\n    e: {forward_m: -150, right_m: 0}",
        )
        .replace("dt_s: 0.5", "dt_s: 0.05")
        .replace("duration_max_s: 600", "duration_max_s: 1800")
    )
    p = write(tmp_path, "m.yaml", text)
    res = cli("validate", str(p), cwd=tmp_path)
    bad_input(res, "mission.duration_max_s", "5 vehicles x 36000 planning steps", "150000")


# --- fly ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["udpout", "tcp", "udpin"])
@pytest.mark.parametrize("confirm", [False, True])
def test_fly_with_an_unresolvable_host_is_bad_input(
    tmp_path: Path, kind: str, confirm: bool
) -> None:
    text = FAST.replace("udpout:127.0.0.1:14561", f"{kind}:no-such-host.invalid:14561")
    p = write(tmp_path, "m.yaml", text)
    before = listing(tmp_path)
    args = ["fly", str(p), "--timeout", "1", "--out", "fo"] + (["--confirm"] if confirm else [])
    res = cli(*args, cwd=tmp_path, timeout=120)
    bad_input(res, "m.yaml", "vehicles.0.link", "no-such-host.invalid")
    assert listing(tmp_path) == before  # no fo/, no partial tlog


def test_fly_confirm_checks_out_before_planning(tmp_path: Path) -> None:
    p = write(tmp_path, "m.yaml", FAST)
    (tmp_path / "taken").write_text("x")
    res = cli("fly", str(p), "--confirm", "--out", "taken", cwd=tmp_path, timeout=120)
    bad_input(res, "taken: --out: exists and is not a directory")


def _run_on_a_terminal(args: list[str], cwd: Path) -> tuple[int, str, str]:
    """Run the CLI with stderr on a pseudo-terminal (80 columns); (rc, stdout, stderr)."""
    import fcntl
    import pty
    import struct
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))
    p = subprocess.Popen(
        [sys.executable, "-m", "mission", *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=slave,
        stdin=subprocess.DEVNULL,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    os.close(slave)
    out = p.stdout.read().decode() if p.stdout else ""
    p.wait(timeout=300)
    err = b""
    try:
        while chunk := os.read(master, 4096):
            err += chunk
    except OSError:  # the terminal is closed once the child is gone
        pass
    os.close(master)
    return p.returncode, out, err.decode(errors="replace")


def test_plan_shows_progress_on_a_terminal_only(tmp_path: Path) -> None:
    m = write(tmp_path, "m.yaml", BASE_YAML)  # dt 0.1: a few seconds of planning
    rc, out, err = _run_on_a_terminal(["plan", str(m), "-o", "p.json"], tmp_path)
    assert rc == 0 and "wrote p.json" in out
    assert "plan formation_c172p_4: planning (up to 6000 steps)" in err
    res = cli("plan", str(m), "-o", "q.json", cwd=tmp_path)  # not a terminal: quiet
    assert res.returncode == 0 and res.stderr == ""
    rc, out, err = _run_on_a_terminal(["plan", str(m), "-o", "r.json", "--quiet"], tmp_path)
    assert rc == 0 and "planning" not in err
