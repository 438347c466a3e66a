"""`make serve` / `python -m opengraspgen.deploy.serve`: a warm grasp server on GraspGen's ZMQ protocol.

The generator and discriminator are loaded once (the DVC outputs by default, as `make infer`) and
requests are answered over ZMQ + msgpack exactly as GraspGen's server answers them, so GraspGen's
`GraspGenClient` works unchanged (keys and extras: opengraspgen.deploy.grasp_service; bytes:
opengraspgen.deploy.wire; our torch-free client: opengraspgen.deploy.client; docs/serving.md).

Built to stay up:

    clients (REQ/DEALER) --tcp--> ROUTER  (the broker: main thread; decodes and checks small
                                    |      requests, answers health / metadata / errors itself)
              messages > INLINE_BYTES|  ^ inproc PULL: "decoded" bells
                                    v   |
                          a decoder thread (pure-Python msgpack: never holds the GIL long)
                                    |
                          jobs queue|      ^ inproc PULL: replies, each worker its own PUSH
                                    v      |
                          N worker threads, one shared GraspPredictor (torch threads limited)

- a slow request holds one worker; the others, and health / metadata, go on, also while a big
  message is being decoded (it is decoded off the broker's thread, in a way that lets the broker
  run: the C unpacker held the GIL, and so the broker, for 2.4 s on a 32 MiB list cloud);
- each infer has a deadline (--timeout, or the request's `timeout_s` if shorter), counted from
  its arrival: past it the client gets {"error": "timeout ..."}, and the worker stops within one
  reverse-diffusion step (the predictor polls the deadline), so it is free for the next request;
  waiting requests beyond workers + --max-queue get {"error": "server busy ..."} at once;
- a cloud of more than the predictor's max_points (16 x the networks' point count) is
  down-sampled at random (seeded by the request's seed) before any work, so --max-points only
  bounds the message (its decoding time and memory);
- a message over --max-bytes is refused by ZMQ itself (ZMQ_MAXMSGSIZE: it never reaches Python,
  the peer is disconnected), a cloud over --max-points, garbage, NaN, a wrong shape or dtype and
  unknown or missing actions get {"error": ...}; a client that leaves mid-request costs nothing
  (its reply is dropped);
- SIGTERM / SIGINT: stop taking work (new requests get an error), finish what is running (at most
  --grace s), reply, exit 0;
- one log line per request: action, points, grasps, ms, status.
"""

from __future__ import annotations

import contextlib
import gc
import itertools
import logging
import math
import os
import queue
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Annotated

import msgpack
import typer
import zmq

from opengraspgen.cli import OptionError, user_errors
from opengraspgen.deploy import options as opt
from opengraspgen.deploy.cloud_filter import DEFAULT as FILTER_DEFAULT
from opengraspgen.deploy.grasp_service import (
    ACTIONS,
    GraspService,
    InferRequest,
    Limits,
    RequestError,
    Stopped,
    as_request,
    short,
)
from opengraspgen.deploy.wire import WireError, packb, unpackb

log = logging.getLogger("opengraspgen.deploy.serve")
app = typer.Typer(add_completion=False, help=__doc__)

DEFAULT_PORT = 5556  # GraspGen's
MiB = 1024 * 1024
# Messages up to this size are decoded in the broker (health, metadata and clouds of up to ~20 000
# points: at most a few ms); bigger ones by the decoder thread.
INLINE_BYTES = 256 * 1024


@dataclass(frozen=True)
class ServerConfig:
    host: str = "127.0.0.1"
    port: int = DEFAULT_PORT  # 0: any free port (the log's "listening on" line names it)
    workers: int = 2
    max_bytes: int = 32 * MiB
    max_queue: int = 16
    grace_s: float = 10.0


@dataclass
class Job:
    id: int
    envelope: list[bytes]
    request: InferRequest
    received: float
    deadline: float
    cancelled: bool = False
    points: int = field(init=False)

    def __post_init__(self) -> None:
        self.points = len(self.request.points)


@dataclass
class Decoded:
    """One message after decoding: its action and checked request, or the error to send."""

    envelope: list[bytes]
    received: float
    action: str = "?"
    points: int = 0
    request: InferRequest | None = None  # infer only
    error: str = ""


@contextlib.contextmanager
def _no_cyclic_gc() -> Iterator[None]:
    """The cyclic garbage collector off for the block: decoding a list cloud makes millions of
    objects (no cycles), which it would traverse again and again, holding the GIL (a quarter of
    the decode time, and pauses of ~0.1 s for the broker)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def split_envelope(frames: list[bytes]) -> tuple[list[bytes], list[bytes]]:
    """ROUTER frames -> (routing envelope up to the empty delimiter, message frames). A REQ peer
    sends [id, b"", body]; a DEALER peer may leave the delimiter out: [id, body]."""
    for i in range(1, len(frames)):
        if frames[i] == b"":
            return frames[: i + 1], frames[i + 1 :]
    return frames[:1], frames[1:]


class ThreadShare:
    """The cores torch may use, shared by the requests in flight: each request start and end sets
    torch's (process-wide) intra-op threads to max(1, total // in flight), so one request alone
    runs on every core (its latency is `make bench-infer`'s) and two at once run on one core each
    (no oversubscription). `set_threads` is torch.set_num_threads (None: a no-op, for tests)."""

    def __init__(self, total: int, set_threads: Callable[[int], None] | None = None):
        self.total, self.set_threads = max(1, total), set_threads
        self.running = 0
        self.lock = threading.Lock()

    def _apply(self) -> None:
        if self.set_threads is not None:
            self.set_threads(max(1, self.total // max(1, self.running)))

    def __enter__(self) -> ThreadShare:  # noqa: PYI034
        with self.lock:
            self.running += 1
            self._apply()
        return self

    def __exit__(self, *exc) -> None:
        with self.lock:
            self.running -= 1
            self._apply()


class GraspServer:
    """The broker and its workers around one GraspService; `serve` blocks until `stop` is set
    (or SIGTERM / SIGINT when run in the main thread) and returns the number of replies sent."""

    def __init__(
        self,
        service: GraspService,
        cfg: ServerConfig = ServerConfig(),
        threads: ThreadShare | None = None,
    ):
        self.service, self.cfg = service, cfg
        self.threads = threads or ThreadShare(1)
        self.jobs: queue.Queue[Job | None] = queue.Queue()
        self.awaiting: dict[int, Job] = {}  # dispatched, reply not yet sent
        self.inflight: set[int] = set()  # dispatched, worker not yet done (includes timed-out ones)
        self.ids = itertools.count(1)
        self.replies = 0
        self.endpoint = ""
        self.to_decode: queue.Queue[tuple[list[bytes], bytes, float] | None] = queue.Queue()
        self.decoded: queue.Queue[Decoded] = queue.Queue()
        self.decoding = 0  # big messages received, not yet dispatched
        self._health = packb({"status": "ok"})
        limits = {
            **service.metadata["limits"],
            "max_bytes": cfg.max_bytes,
            "workers": cfg.workers,
            "max_queue": cfg.max_queue,
        }
        self._metadata = packb({**service.metadata, "limits": limits})

    # -- workers ---------------------------------------------------------------------------
    def _work(self, ctx: zmq.Context, addr: str) -> None:
        push = ctx.socket(zmq.PUSH)
        push.setsockopt(zmq.LINGER, 0)
        push.connect(addr)
        try:
            while (job := self.jobs.get()) is not None:
                head, body = {"id": job.id, "grasps": 0, "status": "skipped"}, b""
                if not job.cancelled:
                    start = time.monotonic()
                    try:
                        with self.threads:
                            reply = self.service.infer(
                                job.request, deadline=job.deadline, cancelled=lambda: job.cancelled
                            )
                        reply["timing"]["queue_ms"] = (start - job.received) * 1000
                        body = packb(reply)
                        head.update(grasps=reply["num_grasps"], status="ok")
                    except Stopped as e:  # past the deadline: the broker answers the timeout
                        head.update(status="stopped", error=str(e))
                        log.debug("serve: request %d stopped: %s", job.id, e)
                    except ValueError as e:  # InputError: too few points left, wrong units, ...
                        body = packb({"error": str(e)})
                        head.update(status="error", error=str(e))
                    except Exception as e:  # a bug must not take the worker down
                        log.exception("serve: infer failed")
                        message = f"internal error: {type(e).__name__}: {e}"
                        body = packb({"error": message})
                        head.update(status="error", error=message)
                push.send_multipart([msgpack.packb(head), body])
        finally:
            push.close()

    # -- broker ----------------------------------------------------------------------------
    def _send(self, front: zmq.Socket, envelope: list[bytes], body: bytes) -> None:
        try:
            front.send_multipart(
                [*envelope, body], flags=zmq.NOBLOCK
            )  # ROUTER drops replies to gone peers
            self.replies += 1
        except zmq.ZMQError as e:
            log.warning("serve: reply not sent (%s)", e)

    def _log(
        self, action: str, points: int, grasps: int, t0: float, status: str, error: str = ""
    ) -> None:
        ms = (time.monotonic() - t0) * 1000
        tail = f" error={short(error, 160)}" if error else ""
        log.info(
            "serve: action=%s points=%d grasps=%d ms=%.1f status=%s%s",
            action,
            points,
            grasps,
            ms,
            status,
            tail,
        )

    def _error(
        self,
        front,
        envelope,
        message: str,
        action: str,
        t0: float,
        points: int = 0,
        status: str = "error",
    ):
        self._send(front, envelope, packb({"error": message}))
        self._log(action, points, 0, t0, status, message)

    def _request(self, front: zmq.Socket, frames: list[bytes], stopping: bool) -> None:
        t0 = time.monotonic()
        envelope, body = split_envelope(frames)
        if len(body) != 1:
            message = f"expected one message frame after the envelope, got {len(body)}"
            return self._error(front, envelope, message, "?", t0)
        if len(body[0]) <= INLINE_BYTES:
            return self._dispatch(front, self._decode(envelope, body[0], t0), stopping)
        if stopping:  # not worth decoding: its answer would be this anyway
            return self._error(front, envelope, "server is shutting down", "?", t0)
        if self._busy():  # a big message is an infer: refused before the work of decoding it
            return self._error(front, envelope, self._busy_message(), "?", t0, 0, "busy")
        self.decoding += 1
        self.to_decode.put((envelope, body[0], t0))

    def _decode(
        self, envelope: list[bytes], raw: bytes, t0: float, interruptible: bool = False
    ) -> Decoded:
        """Decode and check one message (any thread: touches no broker state)."""
        d = Decoded(envelope, t0)
        try:
            req = as_request(unpackb(raw, interruptible=interruptible))
            cloud = req.get("point_cloud")
            d.points = (
                len(cloud)
                if isinstance(cloud, (list, tuple)) or getattr(cloud, "ndim", 0) >= 1
                else 0
            )
            raw_action = req.get("action")
            d.action = raw_action if isinstance(raw_action, str) and raw_action in ACTIONS else "?"
            if raw_action is None:
                raise RequestError(
                    "missing 'action': send {'action': 'health' | 'metadata' | 'infer', ...}"
                )
            if raw_action not in ACTIONS:
                raise RequestError(
                    f"Unknown action: {short(raw_action)} (one of {', '.join(ACTIONS)})"
                )
            if d.action == "infer":
                d.request = self.service.parse(req)
        except (WireError, RequestError) as e:
            d.error = str(e)
        except Exception as e:  # never let one message stop the broker or the decoder
            log.exception("serve: request failed")
            d.error = f"internal error: {type(e).__name__}: {e}"
        return d

    def _busy(self) -> bool:
        return len(self.inflight) + self.decoding >= self.cfg.workers + self.cfg.max_queue

    def _busy_message(self) -> str:
        n = len(self.inflight) + self.decoding
        return f"server busy: {n} infer requests in flight; retry later"

    def _dispatch(self, front: zmq.Socket, d: Decoded, stopping: bool) -> None:
        """Answer a decoded message (health, metadata, an error) or queue its infer job."""
        envelope, t0 = d.envelope, d.received
        if d.error:
            return self._error(front, envelope, d.error, d.action, t0, d.points)
        if stopping:
            return self._error(front, envelope, "server is shutting down", d.action, t0, d.points)
        if d.action == "health":
            self._send(front, envelope, self._health)
            return self._log(d.action, 0, 0, t0, "ok")
        if d.action == "metadata":
            self._send(front, envelope, self._metadata)
            return self._log(d.action, 0, 0, t0, "ok")
        r = d.request
        if self._busy():
            return self._error(front, envelope, self._busy_message(), "infer", t0, d.points, "busy")
        job = Job(next(self.ids), envelope, r, t0, t0 + r.timeout_s)
        if time.monotonic() > job.deadline:  # its decoding took the whole time
            return self._timeout(front, job)
        self.awaiting[job.id] = job
        self.inflight.add(job.id)
        self.jobs.put(job)

    def _decoded(self, front: zmq.Socket, stopping: bool) -> None:
        """Dispatch what the decoder thread has finished."""
        while True:
            try:
                d = self.decoded.get_nowait()
            except queue.Empty:
                return
            self.decoding -= 1
            self._dispatch(front, d, stopping)

    def _decode_loop(self, ctx: zmq.Context, addr: str) -> None:
        """The decoder thread: big messages, one at a time, each followed by a bell."""
        bell = ctx.socket(zmq.PUSH)
        bell.setsockopt(zmq.LINGER, 0)
        bell.connect(addr)
        try:
            while (item := self.to_decode.get()) is not None:
                envelope, raw, t0 = item
                with _no_cyclic_gc():
                    d = self._decode(envelope, raw, t0, interruptible=True)
                del item, raw  # the message's bytes and objects are freed here, not in the broker
                self.decoded.put(d)
                bell.send(b"")
        finally:
            bell.close()

    def _result(self, front: zmq.Socket, frames: list[bytes]) -> None:
        head, body = msgpack.unpackb(frames[0]), frames[1]
        self.inflight.discard(head["id"])
        job = self.awaiting.pop(head["id"], None)
        if job is None:  # timed out (already answered) or skipped
            log.debug("serve: late result of request %d dropped", head["id"])
            return
        if (
            time.monotonic() > job.deadline
        ):  # in before _expire saw it: still a timeout (maybe cut short)
            return self._timeout(front, job)
        self._send(front, job.envelope, body)
        self._log(
            "infer", job.points, head["grasps"], job.received, head["status"], head.get("error", "")
        )

    def _timeout(self, front: zmq.Socket, job: Job) -> None:
        job.cancelled = True
        self.awaiting.pop(job.id, None)
        self._error(
            front,
            job.envelope,
            f"timeout: no result within {job.request.timeout_s:g} s "
            "(server busy or request too large)",
            "infer",
            job.received,
            job.points,
            "timeout",
        )

    def _expire(self, front: zmq.Socket) -> None:
        now = time.monotonic()
        for job in [j for j in self.awaiting.values() if now > j.deadline]:
            self._timeout(front, job)

    def serve(
        self, stop: threading.Event | None = None, ready: Callable[[str], None] | None = None
    ) -> int:
        stop = stop or threading.Event()
        restore = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGTERM, signal.SIGINT):
                restore[sig] = signal.signal(sig, lambda signum, frame: stop.set())
        ctx = zmq.Context()
        front = ctx.socket(zmq.ROUTER)
        front.setsockopt(zmq.MAXMSGSIZE, self.cfg.max_bytes)
        front.setsockopt(
            zmq.RCVHWM, 100
        )  # per peer; beyond it ZMQ stops reading that connection (no loss)
        front.setsockopt(zmq.LINGER, 1000)
        results = ctx.socket(zmq.PULL)
        bells = ctx.socket(zmq.PULL)
        workers: list[threading.Thread] = []
        try:
            front.bind(f"tcp://{self.cfg.host}:{self.cfg.port or '*'}")
            self.endpoint = front.getsockopt_string(zmq.LAST_ENDPOINT)
            addr = f"inproc://grasp-results-{id(self)}"
            results.bind(addr)
            for i in range(self.cfg.workers):
                t = threading.Thread(
                    target=self._work, args=(ctx, addr), name=f"grasp-worker-{i}", daemon=True
                )
                t.start()
                workers.append(t)
            bell_addr = f"inproc://grasp-decoded-{id(self)}"
            bells.bind(bell_addr)
            decoder = threading.Thread(
                target=self._decode_loop, args=(ctx, bell_addr), name="grasp-decoder", daemon=True
            )
            decoder.start()
            workers.append(decoder)
            log.info(
                "serve: listening on %s (workers=%d, timeout=%gs, max points=%d, max bytes=%d)",
                self.endpoint,
                self.cfg.workers,
                self.service.limits.timeout_s,
                self.service.limits.max_points,
                self.cfg.max_bytes,
            )
            if ready:
                ready(self.endpoint)
            self._loop(front, results, bells, stop)
        finally:
            self.to_decode.put(None)
            for _ in workers:
                self.jobs.put(None)
            for t in workers:
                t.join(timeout=1.0)
            results.close(linger=0)
            bells.close(linger=0)
            front.close()
            if any(
                t.is_alive() for t in workers
            ):  # a worker still inside predict: leave it to process exit
                log.warning(
                    "serve: %d workers still busy at exit", sum(t.is_alive() for t in workers)
                )
            else:
                ctx.term()
            for sig, handler in restore.items():
                signal.signal(sig, handler)
        log.info("serve: stopped after %d replies", self.replies)
        return self.replies

    def _loop(
        self, front: zmq.Socket, results: zmq.Socket, bells: zmq.Socket, stop: threading.Event
    ) -> None:
        poller = zmq.Poller()
        poller.register(front, zmq.POLLIN)
        poller.register(results, zmq.POLLIN)
        poller.register(bells, zmq.POLLIN)
        drain_until = None
        while True:
            if stop.is_set() and drain_until is None:
                drain_until = time.monotonic() + self.cfg.grace_s
                log.info(
                    "serve: stopping: finishing %d running requests (at most %g s)",
                    len(self.awaiting),
                    self.cfg.grace_s,
                )
            idle = not self.awaiting and not self.decoding
            if drain_until is not None and (idle or time.monotonic() > drain_until):
                for job in list(self.awaiting.values()):
                    self._error(
                        front,
                        job.envelope,
                        "server shut down before the result",
                        "infer",
                        job.received,
                        job.points,
                        "shutdown",
                    )
                    job.cancelled = True
                self.awaiting.clear()
                return
            events = dict(poller.poll(50))
            for _ in range(256):  # results first (they free workers), then new requests
                if results not in events:
                    break
                try:
                    self._result(front, results.recv_multipart(zmq.NOBLOCK))
                except zmq.Again:
                    break
            if bells in events:
                with contextlib.suppress(zmq.Again):
                    for _ in range(256):
                        bells.recv(zmq.NOBLOCK)
            self._decoded(front, stopping=drain_until is not None)
            for _ in range(256):
                if front not in events:
                    break
                try:
                    frames = front.recv_multipart(zmq.NOBLOCK)
                except zmq.Again:
                    break
                self._request(front, frames, stopping=drain_until is not None)
            self._expire(front)


def check_options(
    port: int,
    workers: int,
    torch_threads: int,
    timeout: float,
    max_points: int,
    max_bytes: int,
    max_queue: int,
    max_grasps: int,
    filter_margin: float,
    grace: float,
) -> None:
    checks = [
        (0 <= port <= 65535, f"--port must be in [0, 65535] (0: any free port), got {port}"),
        (workers >= 1, f"--workers must be >= 1, got {workers}"),
        (torch_threads >= 0, f"--torch-threads must be >= 0 (0 = every core), got {torch_threads}"),
        (math.isfinite(timeout) and timeout > 0, f"--timeout must be > 0 s, got {timeout}"),
        (max_points >= 64, f"--max-points must be >= 64, got {max_points}"),
        (max_bytes >= 1024, f"--max-bytes must be >= 1024, got {max_bytes}"),
        (max_queue >= 0, f"--max-queue must be >= 0, got {max_queue}"),
        (max_grasps >= 1, f"--max-grasps must be >= 1, got {max_grasps}"),
        (
            math.isfinite(filter_margin) and 0 <= filter_margin <= 0.05,
            f"--filter-margin must be in [0, 0.05] m, got {filter_margin}",
        ),
        (math.isfinite(grace) and grace >= 0, f"--grace must be >= 0 s, got {grace}"),
    ]
    for ok, message in checks:
        if not ok:
            raise OptionError(message)


@app.command()
def main(
    generator: opt.GeneratorOpt = opt.GENERATOR,
    discriminator: opt.DiscriminatorOpt = opt.DISCRIMINATOR,
    host: Annotated[
        str,
        typer.Option(
            help="Interface to listen on (0.0.0.0: every interface, for a robot "
            "on another machine; there is no authentication)."
        ),
    ] = "127.0.0.1",
    port: Annotated[
        int, typer.Option(help="TCP port (GraspGen's: 5556; 0: any free port).")
    ] = DEFAULT_PORT,
    workers: Annotated[
        int, typer.Option(help="Inference threads sharing the model (about cores / torch threads).")
    ] = 2,
    torch_threads: Annotated[
        int, typer.Option(help="Cores torch may use, shared by the running requests (0: all).")
    ] = 0,
    timeout: Annotated[
        float, typer.Option(help="s; an infer request gets an error if not answered by then.")
    ] = 30.0,
    max_points: Annotated[
        int,
        typer.Option(
            help="Largest point cloud accepted: bounds the message (its decoding time and memory); "
            "a cloud over 16 x the networks' point count is down-sampled first, so 10^6 points "
            "are answered in seconds."
        ),
    ] = 1_000_000,
    max_bytes: Annotated[
        int,
        typer.Option(
            help="Largest message (ZMQ_MAXMSGSIZE; larger ones are dropped "
            "and the peer disconnected)."
        ),
    ] = 32 * MiB,
    max_queue: Annotated[
        int, typer.Option(help="Infer requests that may wait for a worker; more: 'busy'.")
    ] = 16,
    max_grasps: Annotated[
        int, typer.Option(help="Largest num_grasps / topk_num_grasps accepted.")
    ] = 4000,
    cloud_filter: opt.CloudFilterOpt = True,
    filter_margin: opt.FilterMarginOpt = FILTER_DEFAULT.margin,
    gripper: opt.GripperOpt = None,
    grace: Annotated[
        float, typer.Option(help="s; on SIGTERM / SIGINT, how long running requests may finish.")
    ] = 10.0,
) -> None:
    """Load the models once and answer GraspGen-protocol requests until SIGTERM / SIGINT."""
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", stream=sys.stderr)
    with user_errors():
        check_options(
            port,
            workers,
            torch_threads,
            timeout,
            max_points,
            max_bytes,
            max_queue,
            max_grasps,
            filter_margin,
            grace,
        )
        import torch

        from opengraspgen.deploy.predictor import GraspPredictor

        cores = torch_threads or os.cpu_count() or 1
        torch.set_num_threads(cores)
        predictor = GraspPredictor.load(generator, discriminator)
        desc = predictor.gripper_description(gripper)
        limits = Limits(max_points=max_points, max_num_grasps=max_grasps, timeout_s=timeout)
        service = GraspService(
            predictor, desc, generator, discriminator, limits, cloud_filter, filter_margin
        )
        server = GraspServer(
            service,
            ServerConfig(host, port, workers, max_bytes, max_queue, grace),
            ThreadShare(cores, torch.set_num_threads),
        )
        try:
            server.serve()
        except zmq.ZMQError as e:
            raise RuntimeError(f"cannot listen on tcp://{host}:{port}: {e}") from None


if __name__ == "__main__":
    app()
