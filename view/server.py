"""The operator's view: a read-only web page on loopback, live or replaying a run.

    python -m view.server live --scenario paper_tank [--set KEY=VALUE ...]
    python -m view.server replay runs/<folder>

Live: the server binds a ZeroMQ SUB socket (loopback, port chosen by the OS)
that the world (``sim.service --publish``), the execution level
(``execution.service --publish``) and the tactical level (``tactical.service
--publish``) connect their PUB sockets to, and keeps every ``view_tick``,
``view_fix``, ``view_plan`` and ``view_phase`` of the run (a new run, its time
going back, starts a new picture: the console's missions one after another). Replay: the run
folder's logs are read once (`view.model.load_run`) and the page plays them
with a time slider.

Either way it serves ``view/static/`` and a WebSocket ``/ws`` on
``http://127.0.0.1:<port chosen by the OS>/`` and prints one line to standard
output, ``VIEW url=... sub=...``. A page gets everything so far, then what
comes, in batches every `BATCH_S`. The page can change nothing: whatever a
browser sends on the WebSocket is read and dropped, and the server sends
nothing to the run.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import sys
import time

from .model import PLAN_COLUMNS, RunFolderError, RunModel, hello, load_run
from .scene import scene

STATIC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "static")
#: Files the page is made of; nothing else is served.
FILES = {"/": ("index.html", "text/html; charset=utf-8"),
         "/index.html": ("index.html", "text/html; charset=utf-8"),
         "/view.js": ("view.js", "text/javascript; charset=utf-8"),
         "/view.css": ("view.css", "text/css; charset=utf-8")}
#: Messages of the run the view takes (bridge/schema.json); others are dropped.
VIEW_TYPES = ("view_tick", "view_fix", "view_plan", "view_phase")
#: Period of the batches sent to each page, s.
BATCH_S = 0.1
#: At the end (SIGTERM), the SUB socket is read until every publisher of the
#: run has disconnected (the run's own end: a level's PUB socket closes after
#: its last message left it, `bridge.viewpub.ViewPub.LINGER_MS`) and the socket
#: has then been quiet this long, wall s, so that the run's last messages reach
#: the pages; a quiet gap while a publisher is still connected does not end it
#: (under load the server may be behind the run by seconds)...
DRAIN_QUIET_S = 0.3
#: ...but for no longer than this in all, wall s (a publisher that stays
#: connected, e.g. a level still running when the view is stopped).
#: `view.launch.STOP_TIMEOUT_S` is above this plus `FINAL_MAX_S`.
DRAIN_MAX_S = 10.0
#: After the drain, how long each connected page has to be sent its last batch
#: (the run's end, ``ended``) before the server closes, wall s. A page that
#: reads slowly (a loaded machine) still gets the whole run.
FINAL_MAX_S = 5.0
#: Window over which the live real-time factor is measured, wall s.
RTF_WINDOW_S = 2.0
#: Default address the page is served on: loopback only.
HOST = "127.0.0.1"
#: Content-Security-Policy of every page response: its own files and WebSocket only.
CSP = "default-src 'self'; connect-src 'self' ws://127.0.0.1:* ws://localhost:*; img-src 'self' data:"


class ViewServer:
    """Holds the run's model and the connected pages; `serve` runs it."""

    def __init__(self, scene_dict: dict, mode: str, source: str, model: RunModel | None = None):
        self.scene = scene_dict
        self.mode = mode
        self.source = source
        self.model = model or RunModel(scene_dict)
        self.run_no = 0                 # bumped by a new run (time went back)
        self.ended = mode == "replay"
        self.rtf: float | None = None
        self._rate: list[tuple[float, float]] = []    # (wall s, sim s) of recent ticks
        self.viewers = 0                # pages connected so far
        #: messages taken from the run, by type (printed at the end, view.log)
        self.received: dict[str, int] = {}
        #: publishers connected to the SUB socket now (its monitor, `_watch_peers`)
        self.peers = 0
        #: one future per connected live page, done once its last batch (``ended``) was sent
        self._finals: set = set()
        self.on_first_viewer = None     # callable, once
        self._files = {}
        for path, (name, ctype) in FILES.items():
            with open(os.path.join(STATIC, name), "rb") as fh:
                self._files[path] = (fh.read(), ctype)

    # -- live input ------------------------------------------------------------
    def take(self, msg: dict) -> None:
        """One message from the run (``view_tick``, ``view_fix``, ``view_plan``, ``view_phase``)."""
        self.received[msg["type"]] = self.received.get(msg["type"], 0) + 1
        if msg["type"] == "view_tick":
            if self.model.ticks and msg["t"] < self.model.ticks[-1][0]:
                self.model = RunModel(self.scene)          # time went back: a new run
                self.run_no += 1
                self._rate.clear()
            self.model.add_view_tick(msg)
            now = time.monotonic()
            self._rate.append((now, msg["t"]))
            while self._rate and now - self._rate[0][0] > RTF_WINDOW_S:
                self._rate.pop(0)
            if len(self._rate) > 1 and now > self._rate[0][0]:
                self.rtf = (self._rate[-1][1] - self._rate[0][1]) / (now - self._rate[0][0])
        elif msg["type"] == "view_fix":
            self.model.add_fix(msg["t_detect"], msg["t_applied"], msg["X_v"], msg["Y_v"])
        elif msg["type"] == "view_plan":
            self.model.add_plan(*(msg[k] for k in PLAN_COLUMNS))
        elif msg["type"] == "view_phase" and msg["action"] == "hold":
            # eq 27 judges pose and station phases only (the ones events.jsonl records it for)
            self.model.set_thresholds(msg["phase"], msg["sigma_o_x"], msg["sigma_o_y"], msg["sigma_o_psi"],
                                      msg["w_e"], msg["w_edot"])

    # -- HTTP and WebSocket ------------------------------------------------------
    def process_request(self, connection, request):
        from websockets.datastructures import Headers
        from websockets.http11 import Response
        path = request.path.split("?", 1)[0]
        if path == "/ws":
            origin = request.headers.get("Origin")
            host = request.headers.get("Host", "")
            if origin is not None and origin.split("://", 1)[-1] != host:
                return connection.respond(403, "cross-origin WebSocket refused\n")
            return None                                   # go on with the handshake
        if path not in self._files:
            return connection.respond(404, "not found\n")
        body, ctype = self._files[path]
        headers = Headers([("Content-Type", ctype), ("Content-Length", str(len(body))),
                           ("Cache-Control", "no-store"), ("Content-Security-Policy", CSP),
                           ("X-Content-Type-Options", "nosniff")])
        return Response(200, "OK", headers, body)

    async def page(self, ws) -> None:
        """One connected page: everything so far, then batches; input is dropped."""
        self.viewers += 1
        if self.viewers == 1 and self.on_first_viewer is not None:
            self.on_first_viewer()

        async def drain():
            async for _ in ws:          # read-only: nothing a page sends is acted on
                pass
        drainer = asyncio.ensure_future(drain())
        final = asyncio.get_running_loop().create_future()
        self._finals.add(final)
        try:
            await ws.send(json.dumps(hello(self.scene, self.mode, self.source)))
            run_no, cursor = -1, RunModel.START
            while not drainer.done():
                if run_no != self.run_no:
                    run_no, cursor = self.run_no, RunModel.START
                    await ws.send('{"kind":"reset"}')
                data, cursor = self.model.since(cursor)
                if self.model.news(data) or self.ended:
                    ended = self.ended
                    data.update(kind="data", rtf=self.rtf, ended=ended)
                    await ws.send(json.dumps(data, allow_nan=False))
                    if ended and not final.done():
                        final.set_result(None)      # the page has the whole run
                if self.ended and self.mode == "replay":
                    await drainer
                    break
                await asyncio.sleep(BATCH_S)
        except Exception:               # noqa: BLE001 - a page that went away
            pass
        finally:
            drainer.cancel()
            if not final.done():
                final.set_result(None)              # gone: nothing to wait for
            self._finals.discard(final)

    async def send_finals(self, max_s: float = FINAL_MAX_S) -> None:
        """Mark the run ended and wait (at most ``max_s``, wall s) until every
        connected page has been sent its last batch."""
        self.ended = True
        if self._finals:
            await asyncio.wait(set(self._finals), timeout=max_s)


async def _sub_loop(server: ViewServer, sock) -> None:
    from bridge.schema import SchemaError, decode
    while True:
        data = await sock.recv()
        try:
            msg = decode(data)
        except SchemaError as exc:
            print(f"view: message dropped: {exc}", file=sys.stderr)
            continue
        if msg["type"] in VIEW_TYPES:
            server.take(msg)


async def _watch_peers(server: ViewServer, mon) -> None:
    """Keep ``server.peers``: the publishers connected to the SUB socket, from
    its monitor socket ``mon``."""
    import zmq
    from zmq.utils.monitor import parse_monitor_message
    while True:
        event = parse_monitor_message(await mon.recv_multipart())["event"]
        if event == zmq.EVENT_ACCEPTED:
            server.peers += 1
        elif event == zmq.EVENT_DISCONNECTED:
            server.peers = max(0, server.peers - 1)


async def _drain(server: ViewServer, sock, quiet_s: float = DRAIN_QUIET_S, max_s: float = DRAIN_MAX_S) -> str:
    """Take what the SUB socket still holds or receives until every publisher
    has disconnected and it has then been quiet for ``quiet_s`` (at most
    ``max_s`` in all), wall s. Returns how it ended: "end" or "max"."""
    from bridge.schema import SchemaError, decode
    deadline = time.monotonic() + max_s
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return "max"
        if not await sock.poll(max(1, int(min(quiet_s, left) * 1000))):
            if server.peers == 0:       # the publishers are gone and left nothing more
                return "end"
            continue
        try:
            msg = decode(await sock.recv())
        except SchemaError:
            continue
        if msg["type"] in VIEW_TYPES:
            server.take(msg)


async def serve(server: ViewServer, host: str = HOST, port: int = 0, sub: str | None = None,
                announce=print) -> None:
    """Serve until SIGTERM or SIGINT; announce ``VIEW url=... sub=...`` once listening."""
    from websockets.asyncio.server import serve as ws_serve
    stop = asyncio.get_running_loop().create_future()
    for sig in (signal.SIGTERM, signal.SIGINT):
        asyncio.get_running_loop().add_signal_handler(sig, lambda: stop.done() or stop.set_result(None))
    tasks = []
    ctx = sock = None
    sub_ep = ""
    if sub is not None:
        import zmq
        import zmq.asyncio
        ctx = zmq.asyncio.Context()
        sock = ctx.socket(zmq.SUB)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.RCVHWM, 0)
        sock.setsockopt(zmq.SUBSCRIBE, b"")
        mon = sock.get_monitor_socket(zmq.EVENT_ACCEPTED | zmq.EVENT_DISCONNECTED)
        sock.bind(sub)
        sub_ep = sock.getsockopt_string(zmq.LAST_ENDPOINT)
        tasks.append(asyncio.ensure_future(_sub_loop(server, sock)))
        watcher = asyncio.ensure_future(_watch_peers(server, mon))
    async with ws_serve(server.page, host, port, process_request=server.process_request,
                        compression=None, max_size=2 ** 16) as ws:
        sockname = next(iter(ws.sockets)).getsockname()
        server.url = f"http://{sockname[0]}:{sockname[1]}/"
        announce(f"VIEW url={server.url} sub={sub_ep}")
        await stop
        for t in tasks:
            t.cancel()
        if sock is not None:            # the run's last messages, already on their way
            t0 = time.monotonic()
            how = await _drain(server, sock)
            watcher.cancel()
            print(f"view: run end ({how}, drained in {time.monotonic() - t0:.2f} s, {server.peers} publishers "
                  f"left): taken {json.dumps(server.received, sort_keys=True)}, {len(server.model.ticks)} ticks "
                  f"in the last run", file=sys.stderr, flush=True)
        await server.send_finals()      # each page's loop sends its last batch
    if sock is not None:
        sock.disable_monitor()
        mon.close(0)
        sock.close(0)
        ctx.term()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sp = ap.add_subparsers(dest="cmd", required=True)
    lv = sp.add_parser("live", help="serve the run whose world and execution level publish to --sub")
    lv.add_argument("--scenario", default="paper_tank")
    lv.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    lv.add_argument("--sub", default="tcp://127.0.0.1:*", help="endpoint the SUB socket binds")
    rp = sp.add_parser("replay", help="serve a finished (or half-written) run folder")
    rp.add_argument("run_dir")
    for p in (lv, rp):
        p.add_argument("--host", default=HOST, help="address to serve on (loopback by default)")
        p.add_argument("--port", type=int, default=0, help="port (0: chosen by the OS)")
    args = ap.parse_args(argv)

    def announce(line: str) -> None:
        print(line, flush=True)
        if args.cmd == "replay":
            print(f"replaying {os.path.realpath(args.run_dir)}: open {server.url} (Ctrl-C to stop)", flush=True)

    if args.cmd == "replay":
        try:
            model = load_run(args.run_dir)
        except RunFolderError as exc:
            print(f"replay: {exc}", file=sys.stderr)
            return 2
        server = ViewServer(model.scene, "replay", os.path.realpath(args.run_dir), model)
        sub = None
    else:
        from sim.scenario import ScenarioError, load_scenario
        from sim.scenario import parse_overrides
        try:
            sc = load_scenario(args.scenario, overrides=parse_overrides(args.set))
        except ScenarioError as exc:
            print(f"view: scenario {args.scenario}: {exc}", file=sys.stderr)
            return 2
        server = ViewServer(scene(sc.to_dict()), "live", args.scenario)
        server.on_first_viewer = lambda: print("VIEW viewer", flush=True)
        sub = args.sub
    try:
        asyncio.run(serve(server, args.host, args.port, sub, announce))
    except OSError as exc:
        print(f"view: cannot serve on {args.host}:{args.port}: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
