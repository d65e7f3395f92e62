"""The wire between a worker and a policy's host process: messages, observations, answers.

Messages are JSON, each framed by its length (4 bytes, big-endian; at most
:data:`MAX_MESSAGE_BYTES`), over a Unix socket pair: JSON holds numbers, strings, lists and
maps only, so reading what the host sends can run no code in the worker (nothing it sends is
ever unpickled). Floats travel as their shortest repr, which reads back to the same bits.

An observation's arrays (the images, the camera's intrinsics and pose, the workspace, the
oracle's object geometry) go through shared memory: a ``memfd`` region the worker writes
(:class:`SharedObservations`) and the host maps read-only through a read-only descriptor of its
own (:class:`ObservationReader`); the request names each array's offset, shape and dtype, and
carries the few scalars. The region is sealed against shrinking, so a host cannot make the
worker's mapping fault.

An answer names the grasps as plain numbers (:func:`encode_grasps` in the host,
:func:`decode_grasps` in the worker). The worker checks its form (types, lengths, at most
:data:`MAX_CANDIDATES` candidates, array shapes bounded) and raises :class:`InvalidAnswer` for
anything else; what the numbers mean (finite, inside the image, a 4x4 rigid pose, ...) is
checked where it is in-process, by ``trial.targets.to_world``, so an isolated policy's answer
gives the record the same answer gives in-process. A value that is not a number (a field that
holds a string, a candidate that is not a grasp, predict returning something that is not a
list) travels as the name of its type and comes back as a stand-in of that type's name
(:func:`stand_in`), which the trial refuses as it refuses the original, in the same words.
"""

from __future__ import annotations

import fcntl
import itertools
import json
import math
import mmap
import numbers
import os
import re
import struct
from typing import Any

import numpy as np

from graspbench.errors import GraspbenchError
from graspbench.observation import Observation, ObjectTruth
from graspbench.policies.api import ImageGrasp, PoseGrasp

MAX_MESSAGE_BYTES = 8 << 20
#: Candidates an answer may hold; the host sends the first ones of a longer answer (a trial
#: looks at three times ``TrialParams.max_candidates`` at most).
MAX_CANDIDATES = 1024
#: Entries of a pose's matrix that travel (a larger one travels as its shape alone).
MAX_POSE_ENTRIES = 64
#: Characters of a message (an exception's, a load failure's) the worker keeps.
MAX_TEXT = 300
_ALIGN = 64
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.]{0,63}\Z")
_HEADER = struct.Struct(">I")


class ChannelError(GraspbenchError):
    """A message that breaks the wire's rules (too long, torn, not JSON); one line."""


class InvalidAnswer(GraspbenchError):
    """A host's answer that is not of the form an answer has: the policy's failure."""


# ----------------------------------------------------------------------------- messages


def send(sock, message: Any) -> None:
    data = json.dumps(message, separators=(",", ":")).encode()
    if len(data) > MAX_MESSAGE_BYTES:
        raise ChannelError(f"a message of {len(data)} bytes is over the {MAX_MESSAGE_BYTES} byte limit")
    sock.sendall(_HEADER.pack(len(data)) + data)


def receive(sock) -> Any:
    """The next message; EOFError when the other side is gone, ChannelError for a broken one."""
    (n,) = _HEADER.unpack(_exactly(sock, _HEADER.size))
    if n > MAX_MESSAGE_BYTES:
        raise ChannelError(f"a message of {n} bytes is over the {MAX_MESSAGE_BYTES} byte limit")
    data = _exactly(sock, n)
    try:
        return json.loads(data)
    except (ValueError, RecursionError) as exc:
        raise ChannelError(f"a message that is not JSON ({type(exc).__name__})") from None


def _exactly(sock, n: int) -> bytes:
    buf = bytearray(n)
    view, got = memoryview(buf), 0
    while got < n:
        k = sock.recv_into(view[got:])
        if k == 0:
            raise EOFError("the other side closed the channel")
        got += k
    return bytes(buf)


def text(value: Any, limit: int = MAX_TEXT) -> str:
    """A string the host sent, as one line of at most ``limit`` characters (else InvalidAnswer)."""
    if not isinstance(value, str):
        raise InvalidAnswer(f"a text field holds {type(value).__name__}, not a string")
    return " ".join(value.split())[:limit]


# ----------------------------------------------------------------------------- observations


def _aligned(n: int) -> int:
    return (n + _ALIGN - 1) // _ALIGN * _ALIGN


class SharedObservations:
    """The worker's side of the shared memory: one region, grown as observations need."""

    def __init__(self, size: int = 1 << 20) -> None:
        self.fd = os.memfd_create("graspbench-observation", os.MFD_CLOEXEC | os.MFD_ALLOW_SEALING)
        self.size = mmap.PAGESIZE * max(1, -(-size // mmap.PAGESIZE))
        os.ftruncate(self.fd, self.size)
        # no one can shrink it (which would make the worker's own mapping fault) nor add seals
        fcntl.fcntl(self.fd, fcntl.F_ADD_SEALS, fcntl.F_SEAL_SHRINK | fcntl.F_SEAL_SEAL)
        self.mm = mmap.mmap(self.fd, self.size)

    def reader_fd(self) -> int:
        """A new read-only descriptor of the region (for a host: it can map it, not change it)."""
        return os.open(f"/proc/self/fd/{self.fd}", os.O_RDONLY | os.O_CLOEXEC)

    def _grow(self, need: int) -> None:
        size = mmap.PAGESIZE * (-(-max(need, 2 * self.size) // mmap.PAGESIZE))
        os.ftruncate(self.fd, size)
        self.mm.close()
        self.mm = mmap.mmap(self.fd, size)
        self.size = size

    def write(self, obs: Observation) -> dict:
        """Put ``obs`` in the region; the request's description of it."""
        arrays = [np.ascontiguousarray(a) for a in (obs.rgb, obs.depth, obs.K, obs.T_world_camera,
                                                    obs.workspace_min, obs.workspace_max)]
        truth = None
        if obs.ground_truth is not None:
            truth = []
            for t in obs.ground_truth:
                first = len(arrays)
                arrays += [np.ascontiguousarray(a) for a in (t.position, t.quat_wxyz, *t.parts)]
                truth.append({"name": str(t.name), "category": str(t.category), "mass_kg": _scalar(t.mass_kg, arrays),
                              "friction": _scalar(t.friction, arrays), "first": first, "parts": len(t.parts)})
        scalars = {"table_height": _scalar(obs.table_height, arrays),
                   "gripper_max_width": _scalar(obs.gripper_max_width, arrays)}
        need = sum(_aligned(a.nbytes) for a in arrays)
        if need > self.size:
            self._grow(need)
        where, offset = [], 0
        for a in arrays:
            n = a.nbytes
            if n:
                self.mm[offset:offset + n] = a.reshape(-1).view(np.uint8)
            where.append([offset, list(a.shape), a.dtype.str])
            offset += _aligned(n)
        return {"size": self.size, "arrays": where, **scalars, "truth": truth}

    def close(self) -> None:
        self.mm.close()
        os.close(self.fd)


def _scalar(value: Any, arrays: list) -> int | float | dict:
    """A Python number as itself; a numpy scalar as a 0-d array of its own dtype (``{"array": index}``
    into ``arrays``), so that the host's policy computes with the very type the worker's would."""
    if isinstance(value, np.generic):
        arrays.append(np.asarray(value))
        return {"array": len(arrays) - 1}
    return value if isinstance(value, (int, float)) and not isinstance(value, bool) else float(value)


class ObservationReader:
    """The host's side: the region mapped read-only, remapped when the worker grew it."""

    def __init__(self, fd: int) -> None:
        self.fd, self.mm, self.size = fd, None, 0

    def read(self, header: dict) -> Observation:
        if header["size"] > self.size:
            if self.mm is not None:
                self.mm.close()
            self.mm = mmap.mmap(self.fd, header["size"], prot=mmap.PROT_READ)
            self.size = header["size"]
        arrays = [self._array(*w) for w in header["arrays"]]

        def scalar(v):
            return arrays[v["array"]][()] if isinstance(v, dict) else v

        truth = None
        if header["truth"] is not None:
            truth = tuple(ObjectTruth(name=t["name"], category=t["category"], position=arrays[t["first"]],
                                      quat_wxyz=arrays[t["first"] + 1],
                                      parts=tuple(arrays[t["first"] + 2:t["first"] + 2 + t["parts"]]),
                                      mass_kg=scalar(t["mass_kg"]), friction=scalar(t["friction"]))
                          for t in header["truth"])
        rgb, depth, K, T, wmin, wmax = arrays[:6]
        return Observation(rgb=rgb, depth=depth, K=K, T_world_camera=T, table_height=scalar(header["table_height"]),
                           workspace_min=wmin, workspace_max=wmax,
                           gripper_max_width=scalar(header["gripper_max_width"]), ground_truth=truth)

    def _array(self, offset: int, shape: list[int], dtype: str) -> np.ndarray:
        dt = np.dtype(dtype)
        count = math.prod(shape)
        return np.frombuffer(self.mm, dtype=dt, count=count, offset=offset).reshape(shape).copy()


# ----------------------------------------------------------------------------- answers (host side)


def _number(value: Any) -> float | dict:
    """A real number as a float; anything else (bool included, as the trial refuses it) as its type's name."""
    if isinstance(value, bool) or not isinstance(value, (numbers.Real, np.floating, np.integer)):
        return {"type": type(value).__name__}
    return float(value)


def _pose(T: Any) -> dict:
    try:
        arr = np.asarray(T, dtype=float)
    except (TypeError, ValueError):
        return {"type": type(T).__name__}
    if arr.size > MAX_POSE_ENTRIES:
        return {"shape": list(arr.shape), "values": None}
    return {"shape": list(arr.shape), "values": arr.reshape(-1).tolist()}


def encode_grasps(candidates: Any) -> dict:
    """What ``predict`` returned, for the wire: ``{"grasps": [...]}`` (its first
    :data:`MAX_CANDIDATES` candidates), or ``{"returned": type name}`` for something that is
    not a list of them. Raises what iterating it raises."""
    if candidates is None:
        return {"grasps": []}
    if isinstance(candidates, (str, bytes)) or (isinstance(candidates, np.ndarray) and candidates.ndim == 0):
        return {"returned": type(candidates).__name__}
    try:
        it = iter(candidates)
    except TypeError:
        return {"returned": type(candidates).__name__}
    out = []
    for g in itertools.islice(it, MAX_CANDIDATES):
        if isinstance(g, ImageGrasp):
            out.append(["image", *(_number(v) for v in (g.u, g.v, g.angle, g.width_px, g.quality))])
        elif isinstance(g, PoseGrasp):
            out.append(["pose", _pose(g.T_world_tcp), _number(g.width_m), _number(g.quality)])
        else:
            out.append(["other", type(g).__name__])
    return {"grasps": out}


# ----------------------------------------------------------------------------- answers (worker side)


_STAND_INS: dict[str, type] = {}


def stand_in(type_name: str) -> object:
    """An object whose type has the name ``type_name`` and nothing else: a value the host could
    not send, standing in for it (``str`` and ``bytes`` stand in as empty ones, ``ndarray`` as a
    0-d array: what the trial tells apart)."""
    if type_name == "str":
        return ""
    if type_name == "bytes":
        return b""
    if type_name == "ndarray":
        return np.array(0.0)
    if type_name not in _STAND_INS:
        _STAND_INS[type_name] = type(type_name, (), {"__slots__": (), "__module__": "graspbench.policy_process"})
    return _STAND_INS[type_name]()


def _type_name(value: Any) -> str:
    if not (isinstance(value, str) and _NAME.match(value)):
        raise InvalidAnswer("a type name that is not a Python identifier")
    return value.rpartition(".")[2] or "object"


def _wire_number(value: Any):
    if isinstance(value, dict) and set(value) == {"type"}:
        return stand_in(_type_name(value["type"]))
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidAnswer(f"a number field holds {type(value).__name__}")
    return float(value)


def _wire_pose(value: Any):
    if not isinstance(value, dict):
        raise InvalidAnswer("a pose that is not a map")
    if set(value) == {"type"}:
        return stand_in(_type_name(value["type"]))
    if set(value) != {"shape", "values"}:
        raise InvalidAnswer("a pose with other fields than shape and values")
    shape = value["shape"]
    if not (isinstance(shape, list) and len(shape) <= 8
            and all(isinstance(n, int) and not isinstance(n, bool) and 0 <= n < 2 ** 31 for n in shape)):
        raise InvalidAnswer("a pose whose shape is not a short list of sizes")
    values = value["values"]
    if values is None:
        if math.prod(shape) <= MAX_POSE_ENTRIES:
            raise InvalidAnswer("a small pose without its values")
        return np.broadcast_to(0.0, tuple(shape))  # the shape is what the trial refuses it for
    if not (isinstance(values, list) and len(values) == math.prod(shape) <= MAX_POSE_ENTRIES):
        raise InvalidAnswer("a pose whose values do not fill its shape")
    return np.array([_wire_float(v) for v in values], dtype=float).reshape(shape)


def _wire_float(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidAnswer(f"a pose entry holds {type(value).__name__}")
    return float(value)


def decode_grasps(answer: Any):
    """The worker's reading of an answer :func:`encode_grasps` made: a list of ImageGrasp and
    PoseGrasp (stand-ins where the host named a type), or the stand-in of what predict returned.
    Raises InvalidAnswer for anything else."""
    if not isinstance(answer, dict):
        raise InvalidAnswer("an answer that is not a map")
    if set(answer) == {"returned"}:
        return stand_in(_type_name(answer["returned"]))
    grasps = answer.get("grasps")
    if set(answer) != {"grasps"} or not isinstance(grasps, list):
        raise InvalidAnswer("an answer without its list of grasps")
    if len(grasps) > MAX_CANDIDATES:
        raise InvalidAnswer(f"{len(grasps)} candidates, more than the {MAX_CANDIDATES} an answer may hold")
    out = []
    for i, g in enumerate(grasps, 1):
        kind = g[0] if isinstance(g, list) and g else None
        if kind == "image" and len(g) == 6:
            out.append(ImageGrasp(*(_wire_number(v) for v in g[1:])))
        elif kind == "pose" and len(g) == 4:
            out.append(PoseGrasp(_wire_pose(g[1]), _wire_number(g[2]), _wire_number(g[3])))
        elif kind == "other" and len(g) == 2:
            out.append(stand_in(_type_name(g[1])))
        else:
            raise InvalidAnswer(f"candidate {i} is not an image grasp, a pose grasp or a named other value")
    return out
