"""The policy host: the one process that imports, builds and runs an isolated policy.

``python -m graspbench.running.isolation.host --socket FD --observations FD [--keeper]``, started
by a worker's :class:`~graspbench.running.isolation.proxy.IsolatedPolicy` (under bubblewrap in
the sandbox). It reads the policy's spec, builds the policy, says what it is (its record label,
``name``, ``inputs``, ``needs_ground_truth``), then answers each request: ``reset`` with a seed,
``predict`` with an observation in the shared memory (:mod:`~graspbench.running.isolation.channel`).
Whatever the policy raises (SystemExit and KeyboardInterrupt included) is sent back by name and
message; the host goes on.

It adopts the orphans of every process the policy starts (a child subreaper), so they stay in
its tree for the worker to end after each trial, and ends with its parent. With ``--keeper``
(outside the sandbox, where no PID namespace does it) the process first forks: the parent stays
behind as a keeper that runs no policy code, reaps, and when the host ends, however it ends,
kills whatever is left of its tree and exits with the host's status (128 + the signal of a
killed host, as bubblewrap reports one).
"""

from __future__ import annotations

import argparse
import os
import socket
import sys

from graspbench.running.isolation import tree


def _keep(host_pid: int, fds: tuple[int, ...]) -> None:
    for fd in fds:  # only the host holds the channel: its end is the worker's end of file
        os.close(fd)
    while True:
        try:
            pid, status = os.wait()
        except ChildProcessError:
            os._exit(0)
        except InterruptedError:
            continue
        if pid == host_pid:
            tree.end_descendants(os.getpid())
            code = os.waitstatus_to_exitcode(status)
            os._exit(128 - code if code < 0 else code)


def serve(sock: socket.socket, observations_fd: int) -> None:
    """Build the policy the first message names, then answer requests until the worker leaves."""
    from graspbench.errors import describe
    from graspbench.policies.registry import PolicySpec, load_policy, policy_label
    from graspbench.running.backends.worker import describe_load_error
    from graspbench.running.isolation import channel

    reader = channel.ObservationReader(observations_fd)
    first = channel.receive(sock)
    spec = PolicySpec(first["spec"][0], tuple((k, v) for k, v in first["spec"][1]))
    try:
        policy = load_policy(spec)
        label = policy_label(spec)
        about = {"label": label, "name": str(policy.name), "inputs": sorted(str(i) for i in policy.inputs),
                 "needs_ground_truth": bool(policy.needs_ground_truth)}
    except BaseException as exc:  # noqa: B036 - whatever loading does is the policy's, told in one line
        channel.send(sock, {"failed": describe_load_error(spec, exc)[:channel.MAX_TEXT]})
        return
    channel.send(sock, {"hello": about})
    while True:
        try:
            request = channel.receive(sock)
        except (EOFError, OSError):
            return
        rid, op = request.get("id"), request.get("op")
        if op == "exit":
            return
        try:
            if op == "reset":
                tree.reap_children()  # what the worker ended after the last trial
                policy.reset(request["seed"])
                answer = {"done": True}
            elif op == "predict":
                answer = channel.encode_grasps(policy.predict(reader.read(request["observation"])))
            else:
                answer = {"raised": ["ValueError", f"unknown request {op!r}"]}
        except BaseException as exc:  # noqa: B036 - SystemExit and KeyboardInterrupt too: the policy's own
            answer = {"raised": [type(exc).__name__, str(exc)[:channel.MAX_TEXT]]}
        try:
            channel.send(sock, {"id": rid, **answer})
        except (channel.ChannelError, TypeError, ValueError) as exc:
            channel.send(sock, {"id": rid, "raised": [type(exc).__name__, describe(exc)]})


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="graspbench.running.isolation.host")
    p.add_argument("--socket", type=int, required=True)
    p.add_argument("--observations", type=int, required=True)
    p.add_argument("--keeper", action="store_true")
    args = p.parse_args(argv)
    tree.die_with_parent()
    if args.keeper:
        tree.become_subreaper()
        pid = os.fork()
        if pid:
            _keep(pid, (args.socket, args.observations))
        tree.die_with_parent()  # the keeper's death ends the host
    tree.become_subreaper()  # (a fork does not inherit it)
    for fd in (args.socket, args.observations):
        os.set_inheritable(fd, False)  # nothing the policy starts holds the channel
    sock = socket.socket(fileno=args.socket)
    try:
        serve(sock, args.observations)
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        tree.end_descendants(os.getpid())
        os._exit(0)


if __name__ == "__main__":
    main()
