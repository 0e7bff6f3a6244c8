"""`play --secure`: the whole game over TLS and the router's access rules, on loopback.

Throwaway credentials for this game's robots (secure.py, in a temporary directory removed
afterwards), a router in this process running the generated `router.json5` (TLS only,
client certificates, deny by default), the coordinator a client of it with its own
credential, and each agent process a client with its robot's; the gateway of `--hardware`
and the page of `--monitor` join with the gateway's and the read-only monitor's. So every
message of the game crosses the router's rules, as in a secured lab, and CI exercises all
of it.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import zenoh

from chaincatch.deploy.deployment import Deployment, Process
from chaincatch.deploy.play import PlayNetwork
from chaincatch.deploy.processes import free_port
from chaincatch.deploy.secure import secure_files, write_files
from chaincatch.errors import TransportError
from chaincatch.protocol.access import COORDINATOR, ROBOT, Part, config_file
from chaincatch.protocol.zconfig import ZenohOptions, build_config
from chaincatch.protocol.zenoh_transport import ZenohTransport

HOST = "localhost"


def loopback_deployment(game: str, names: Sequence[str], endpoint: str) -> Deployment:
    """A deployment of this machine only: a router on `endpoint`, every part its client."""
    client = ZenohOptions(connect=(endpoint,))
    processes = (
        Process("router", "router", HOST, (), ZenohOptions(listen=(endpoint,))),
        Process("coordinator", "coordinator", HOST, (), client),
        *(Process("agent", name, HOST, (), client) for name in names),
    )
    return Deployment(game, processes, tuple(names))


@contextmanager
def secure_network(names: Sequence[str], game: str, tries: int = 5) -> Iterator[PlayNetwork]:
    """A secured router on a free 127.0.0.1 port, and the coordinator's transport through it."""
    with tempfile.TemporaryDirectory(prefix="chaincatch-secure-") as tmp:
        creds = Path(tmp) / "creds"
        for attempt in range(tries):
            endpoint = f"tcp/127.0.0.1:{free_port()}"
            write_files(secure_files(loopback_deployment(game, names, endpoint)), creds, True)
            try:
                router = ZenohTransport.open(_config(creds / "router.json5"))
            except TransportError:
                if attempt == tries - 1:
                    raise
                continue  # another process took the port between our probe and the bind
            coordinator = _config(creds / config_file(Part(COORDINATOR)))
            with router, ZenohTransport.open(coordinator, retry_for=5.0) as transport:
                yield PlayNetwork(
                    transport,
                    endpoint.replace("tcp/", "tls/", 1),
                    lambda name: ZenohOptions(config=str(creds / config_file(Part(ROBOT, name)))),
                    lambda part: ZenohOptions(config=str(creds / config_file(Part(part)))),
                )
            return


def _config(path: Path) -> zenoh.Config:
    return build_config(ZenohOptions(config=str(path)))
