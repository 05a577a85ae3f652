"""``python -m lerobot_daiss.evaluation.faults.franky_sim_loopback <run_server args>``:
franky-sim's server with its UDP socket on the server's own address.

franky-sim 1.0.4 binds the UDP socket through which a connected client streams commands to
``0.0.0.0`` (``FrankaServer._setup_udp_connection``), so while a client is connected the
simulated arm takes commands from any host that reaches this machine. Here that method is
wrapped: once franky-sim has set up its link, the socket is replaced by one bound to the
address the TCP server listens on (``--hostname``, a loopback address), and the server runs
as ``python -m franky_sim.run_server`` would. Everything else is franky-sim's.
"""

from __future__ import annotations

import socket

from franky_sim import franka_server, run_server

_setup_udp_connection = franka_server.FrankaServer._setup_udp_connection


def _setup_udp_connection_on_own_address(self, network_udp_port: int) -> None:
    _setup_udp_connection(self, network_udp_port)
    self._FrankaServer__udp_socket.close()
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp.bind((self.hostname, 0))
    udp.setblocking(False)
    self._FrankaServer__udp_socket = udp
    self._FrankaServer__udp_receiver = franka_server.NonBlockingReceiver(udp)


def main() -> None:
    franka_server.FrankaServer._setup_udp_connection = _setup_udp_connection_on_own_address
    run_server.main()


if __name__ == "__main__":
    main()
