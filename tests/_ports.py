"""Free loopback UDP ports, and the bundled formation mission moved onto them."""

from __future__ import annotations

import socket
from pathlib import Path

FORMATION = Path(__file__).resolve().parents[1] / "examples" / "formation_c172p_4.yaml"


def free_udp_ports(n: int) -> list[int]:
    """``n`` distinct UDP ports on 127.0.0.1 that were free a moment ago (all bound at once,
    so no two are the same)."""
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    ports = [int(s.getsockname()[1]) for s in socks]
    for s in socks:
        s.close()
    return ports


def formation_on_free_ports(tmp_path: Path, name: str = "formation.yaml") -> tuple[Path, list[int]]:
    """The bundled 4-vehicle formation with every vehicle's ``udpout`` link on a free port.

    Args:
        tmp_path: folder for the mission file.
        name: its file name.

    Returns:
        The mission file and the ports, in vehicle order.
    """
    text = FORMATION.read_text()
    ports = free_udp_ports(4)
    for i, p in enumerate(ports):
        text = text.replace(f"udpout:127.0.0.1:1456{i + 1}", f"udpout:127.0.0.1:{p}")
    path = tmp_path / name
    path.write_text(text)
    return path, ports
