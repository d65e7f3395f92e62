"""The policy server of a Ray run: one :class:`~graspbench.running.backends.policy_server.PolicyServer` in a Ray actor.

On Ray the workers may be on any machine of the cluster, and a Unix socket reaches only its
own. :class:`RayPolicyServer` (the driver's handle, with the local server's interface: ``start``
/ ``close``, ``served``, ``address``, ``stats``, ``max_batch``, ``wait_s``) starts one actor,
:class:`ServerActor`, which runs the same server listening on a TCP port of its node's address
(the key guards it as it guards the socket); each task carries that address, so a worker on any
node reaches it. Where it runs:

  - a served policy runs on CUDA (``--policy grconvnet:device=cuda``; the option is part of the
    record's policy name) and the cluster has a GPU: the actor asks Ray for one, so it runs on a
    GPU node and Ray sets ``CUDA_VISIBLE_DEVICES`` for it and for the predictor process it
    starts (a GPU's batched results equal single-image ones to float rounding, which can move
    the last bits);
  - else on any node, asking for no CPU (like the local server, it is a process beside the
    workers; on a machine with few cores it competes with them).

Policy files travel packed (:mod:`graspbench.running.backends.portable`) as they do with tasks: the
server loads the unpacked copy on its node and serves it under the run's own spec. Everything
the server does for a prediction that raises, hangs or ends its predictor holds (it is the same
server). The actor lost (killed, or its node gone) is the ``error`` of the trials that ask it
afterwards, as a lost local server is; a worker's wait on a lost node ends within about 25 s
(TCP keepalive, :data:`~graspbench.running.backends.policy_server.KEEPALIVE`).
"""

from __future__ import annotations

from typing import Sequence

from graspbench.policies.registry import PolicySpec
from graspbench.running.backends.base import ServerAddress
from graspbench.running.backends.policy_server import START_TIMEOUT_S, PolicyServer, PolicyServerError

#: Seconds the actor may wait to be placed (a busy GPU node) before the run gives up.
PLACE_TIMEOUT_S = 120.0
#: Seconds the actor gets to stop its server before it is killed.
STOP_TIMEOUT_S = 10.0


class ServerActor:
    """The Ray actor: runs one policy server on its node (see the module docstring)."""

    def __init__(self) -> None:
        self._server: PolicyServer | None = None

    def start(self, packed: list, options: dict) -> tuple:
        """Unpack the policies, start the server; ``("ready", served pairs, address, where)`` or
        ``("failed", one line)``."""
        import ray

        from graspbench.running.backends.portable import unpack_policy

        try:
            load_as = {}
            for p in packed:
                local = unpack_policy(p)
                if local != p.spec:
                    load_as[p.spec] = local
            self._server = PolicyServer([p.spec for p in packed], host=ray.util.get_node_ip_address(),
                                        load_as=load_as, **options).start()
        except (Exception, SystemExit) as exc:
            why = str(exc) if isinstance(exc, PolicyServerError) else f"{type(exc).__name__}: {exc}"
            return ("failed", why)
        ctx = ray.get_runtime_context()
        where = {"node": ctx.get_node_id(), "gpus": [str(g) for g in ray.get_gpu_ids()]}
        return ("ready", list(self._server.served.items()), self._server.address, where)

    def stats(self, timeout_s: float) -> dict[int, int]:
        return self._server.stats(timeout_s)

    def stop(self) -> None:
        if self._server is not None:
            self._server.close()
            self._server = None


class RayPolicyServer:
    """A policy server for the workers of ``backend`` (a :class:`~graspbench.running.backends.ray_backend.RayBackend`),
    in a Ray actor. The arguments are :class:`~graspbench.running.backends.policy_server.PolicyServer`'s;
    ``max_batch`` None: the backend's worker count once it is connected. ``gpu``: ask for a GPU
    (default: when a served spec's ``device`` is CUDA and the cluster has a GPU). After
    ``start``, ``where`` says the actor's node and GPUs."""

    def __init__(self, backend, specs: Sequence[PolicySpec], max_batch: int | None = 8, wait_s: float = 0.005,
                 start_timeout_s: float = START_TIMEOUT_S, threads: int | None = None,
                 hang_s: float | None = None, gpu: bool | None = None) -> None:
        PolicyServer(specs, 1 if max_batch is None else max_batch, wait_s, start_timeout_s, threads,
                     hang_s)  # the same checks, one line each
        self.backend, self.specs = backend, list(specs)
        self.max_batch, self.wait_s, self.start_timeout_s = max_batch, float(wait_s), float(start_timeout_s)
        self.threads, self.hang_s = threads, hang_s
        self.gpu = gpu
        self.served: dict[PolicySpec, str] = {}
        self.address: ServerAddress | None = None
        self.where: dict | None = None
        self._actor = None

    def start(self) -> "RayPolicyServer":
        self.backend.connect()
        ray = self.backend.ray
        if self.max_batch is None:
            self.max_batch = max(1, int(self.backend.workers or 1))
        gpu = self.gpu
        if gpu is None:
            cuda = any(str(s.kwargs.get("device", "")).startswith("cuda") for s in self.specs)
            gpu = cuda and ray.cluster_resources().get("GPU", 0) >= 1
        packed = [self.backend.packed_policy(s) for s in self.specs]
        cls = ray.remote(ServerActor).options(num_cpus=0, num_gpus=1 if gpu else 0, max_restarts=0,
                                              max_task_retries=0, **self.backend.actor_options())
        try:
            self._actor = cls.remote()
            options = {"max_batch": self.max_batch, "wait_s": self.wait_s, "start_timeout_s": self.start_timeout_s,
                       "threads": self.threads, "hang_s": self.hang_s}
            ref = self._actor.start.remote(packed, options)
            ready, _ = ray.wait([ref], timeout=PLACE_TIMEOUT_S + self.start_timeout_s)
            if not ready:
                raise PolicyServerError(f"the policy server's Ray actor did not start within "
                                        f"{PLACE_TIMEOUT_S + self.start_timeout_s:g} s"
                                        + (": is a GPU free (ray status)?" if gpu else ""))
            try:
                msg = ray.get(ref)
            except Exception as exc:
                from graspbench.running.backends.ray_backend import ray_says

                raise PolicyServerError(f"the policy server's Ray actor ended while starting ({ray_says(exc)})") from None
            if msg[0] == "failed":
                raise PolicyServerError(f"the policy server {msg[1]}")
        except BaseException:
            self.close()
            raise
        self.served = dict(msg[1])
        self.address, self.where = msg[2], msg[3]
        return self

    def stats(self, timeout_s: float = 10.0) -> dict[int, int]:
        """As :meth:`PolicyServer.stats`, asked through the actor."""
        if self._actor is None:
            raise PolicyServerError("the policy server is not running")
        ray = self.backend.ray
        try:
            return ray.get(self._actor.stats.remote(timeout_s), timeout=timeout_s + STOP_TIMEOUT_S)
        except Exception as exc:
            from graspbench.running.backends.ray_backend import ray_says

            raise PolicyServerError(f"cannot reach the policy server's Ray actor ({ray_says(exc)})") from None

    def close(self) -> None:
        actor, self._actor = self._actor, None
        self.address = None
        if actor is None:
            return
        ray = self.backend.ray
        try:
            ray.get(actor.stop.remote(), timeout=STOP_TIMEOUT_S)
        except Exception:  # gone already, or stuck: the kill below ends it (its server ends with it)
            pass
        finally:
            try:
                ray.kill(actor, no_restart=True)
            except Exception:
                pass

    def __enter__(self) -> "RayPolicyServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()
