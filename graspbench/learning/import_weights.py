"""Published weights of the reference networks made into graspbench weights files.

``graspbench import-weights FILE --net NET --out OUT.pt`` reads a file as its network's authors
published it and writes a graspbench weights file (:mod:`graspbench.learning.weights`) that
``NET:weights=OUT.pt`` runs as the authors ran it, with no further options.

What it reads (NET is ``ggcnn``, ``ggcnn2`` or ``grconvnet``):

- a plain state dict, or a pickle of the whole model object (GR-ConvNet's; GG-CNN's whole-model
  releases too), in torch's legacy (pre-zip) or zip format;
- through :class:`RestrictedUnpickler`, never ``pickle.load``: only the globals in
  :data:`ALLOWED_GLOBALS` (the known model classes, mapped to :class:`ModuleRecord` stand-ins
  that keep attributes and run no code; ``collections.OrderedDict``; torch's storage types and
  tensor-rebuild functions) load, and any other is a one-line :class:`ImportWeightsError`. No
  code of the authors' is needed or run.

What it writes: the authors' tensors under graspbench's names (GR-ConvNet's ``res1..res5`` are
``res.0..res.4``), checked against the graspbench network's own shapes and parameter count, and
the conventions the weights were trained with (:data:`PUBLISHED`):

- ``view``: "camera", the camera's own image (the authors' nets are not re-projected into
  graspbench's training view: :mod:`graspbench.learning.virtual_view`);
- ``frame``: the network frame the authors fed (:class:`graspbench.learning.net_frame.NetFrame`):
  a centred crop at native resolution, 300 px (GG-CNN) or 224 px (GR-ConvNet), no resize;
- ``maps.angle``: "ccw", the authors' angle turns counter-clockwise on screen (their rectangles'
  angle is atan2(-dy, dx)), so their sin head is read with the opposite sign to graspbench's
  "cw" (an ImageGrasp's angle turns from +u towards +v);
- ``maps.width_scale_px``: the opening in px that a width output of 1 means, as the weights
  were trained: 150 for GG-CNN, 112 (the 224 px input's half) for GR-ConvNet;
- ``provenance``: the source file's name, size and sha256, and the importer's version.
"""

from __future__ import annotations

import hashlib
import io
import math
import os
import pickle
import re
import zipfile
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from graspbench.errors import GraspbenchError

IMPORTER_VERSION = 1
LEGACY_MAGIC = 0x1950A86A20F9469CFC6C  # the first pickle of a legacy torch file
LEGACY_PROTOCOL = 1001  # its second


class ImportWeightsError(GraspbenchError):
    """A published weights file graspbench cannot import (one line: which file, what is wrong)."""


class ModuleRecord:
    """Stand-in for a pickled model object (the authors' class or a torch.nn layer): it keeps the
    attributes the pickle gives it and runs nothing."""

    qualified_name = "?"

    def __setstate__(self, state):
        if not isinstance(state, dict):
            raise ImportWeightsError(f"a {self.qualified_name} whose state is not a dict")
        self.__dict__.update(state)


def _stand_in(qualified: str) -> type:
    return type(qualified.rsplit(".", 1)[-1], (ModuleRecord,), {"qualified_name": qualified})


_STORAGE_DTYPES = {"FloatStorage": "float32", "DoubleStorage": "float64", "HalfStorage": "float16",
                   "BFloat16Storage": "bfloat16", "LongStorage": "int64", "IntStorage": "int32",
                   "ShortStorage": "int16", "CharStorage": "int8", "ByteStorage": "uint8", "BoolStorage": "bool"}


@dataclass(frozen=True)
class StorageType:
    """A torch storage class named in a pickle (``torch.FloatStorage``): the dtype it holds."""

    dtype: str


@dataclass
class TensorRef:
    """A tensor to be made once its storage's bytes are read: ``_rebuild_tensor_v2``'s arguments."""

    storage: "StorageRef"
    offset: int
    size: tuple[int, ...]
    stride: tuple[int, ...]

    def tensor(self, torch):
        """The tensor, a copy of its storage's bytes (little-endian, as torch writes them)."""
        data, dtype = self.storage.data, getattr(torch, self.storage.dtype)
        if data is None:
            raise ImportWeightsError(f"storage {self.storage.key!r} has no data")
        try:
            size, stride, offset = tuple(int(n) for n in self.size), tuple(int(n) for n in self.stride), int(self.offset)
            last = offset + sum((n - 1) * st for n, st in zip(size, stride)) if all(n > 0 for n in size) else offset
            if len(size) != len(stride) or min(stride + (offset,), default=0) < 0 or last >= max(self.storage.numel, 1) \
                    or math.prod(size) > 1 << 28:
                raise ValueError("out of bounds")
            flat = torch.frombuffer(bytearray(data), dtype=dtype) if data else torch.empty(0, dtype=dtype)
            return flat.as_strided(size, stride, offset).clone()
        except (RuntimeError, ValueError, TypeError):
            raise ImportWeightsError(f"a tensor of shape {self.size} reaches past its storage "
                                     f"{self.storage.key!r} (a damaged file?)") from None


@dataclass
class StorageRef:
    key: str
    dtype: str
    numel: int
    data: bytes | None = None


def _rebuild_tensor(storage, storage_offset, size, stride, requires_grad=False, backward_hooks=None,
                    metadata=None):
    if not isinstance(storage, StorageRef):
        raise ImportWeightsError("a tensor whose storage is not a storage")
    return TensorRef(storage, int(storage_offset), tuple(int(s) for s in size), tuple(int(s) for s in stride))


def _rebuild_parameter(data, requires_grad=False, backward_hooks=None):
    return data


def _reconstruct(cls, base, state):  # copyreg._reconstructor, as protocol-0/1 pickles build objects
    if not (isinstance(cls, type) and issubclass(cls, ModuleRecord)):
        raise ImportWeightsError("copyreg._reconstructor of a class that is not a known model class")
    return cls.__new__(cls)


#: The model classes graspbench knows in the published files, by network.
MODEL_CLASSES: dict[str, tuple[str, ...]] = {
    "ggcnn": ("models.ggcnn.GGCNN",),
    "ggcnn2": ("models.ggcnn2.GGCNN2",),
    "grconvnet": ("inference.models.grconvnet3.GenerativeResnet", "inference.models.grconvnet3.ResidualBlock"),
}
_TORCH_LAYERS = ("torch.nn.modules.conv.Conv2d", "torch.nn.modules.conv.ConvTranspose2d",
                 "torch.nn.modules.batchnorm.BatchNorm2d", "torch.nn.modules.dropout.Dropout",
                 "torch.nn.modules.container.Sequential", "torch.nn.modules.activation.ReLU",
                 "torch.nn.modules.pooling.MaxPool2d", "torch.nn.modules.upsampling.UpsamplingBilinear2d")

#: Every global a published file may name, and what it loads as.
ALLOWED_GLOBALS: dict[str, Any] = {
    "collections.OrderedDict": OrderedDict,
    "torch._utils._rebuild_tensor_v2": _rebuild_tensor,
    "torch._utils._rebuild_parameter": _rebuild_parameter,
    "copyreg._reconstructor": _reconstruct,
    "builtins.object": object,
    "builtins.set": set,
    "__builtin__.set": set,  # protocol 2 pickles name Python 2's module
    **{f"torch.{name}": StorageType(dtype) for name, dtype in _STORAGE_DTYPES.items()},
    **{q: _stand_in(q) for q in _TORCH_LAYERS + tuple(c for cs in MODEL_CLASSES.values() for c in cs)},
}


class RestrictedUnpickler(pickle.Unpickler):
    """An unpickler that loads only :data:`ALLOWED_GLOBALS` and torch's storage references;
    ``storages`` collects the storages the pickle names, by key."""

    def __init__(self, f, source: str, storage_data: Callable[[str], bytes] | None = None):
        super().__init__(f)
        self.source = source
        self.storages: dict[str, StorageRef] = {}
        self.storage_data = storage_data  # zip files: the bytes of a storage, by key

    def find_class(self, module: str, name: str):
        q = f"{module}.{name}"
        try:
            return ALLOWED_GLOBALS[q]
        except KeyError:
            raise ImportWeightsError(f"{self.source}: names {q}, which graspbench does not load (it loads "
                                     f"only the known model classes and torch's tensors)") from None

    def persistent_load(self, pid):
        if not isinstance(pid, tuple) or not pid:
            raise ImportWeightsError(f"{self.source}: an unknown persistent reference {pid!r}")
        kind = pid[0].decode("ascii") if isinstance(pid[0], bytes) else pid[0]
        if kind == "module":  # a legacy file's record of a model class and its source; the class only
            if not (isinstance(pid[1], type) and issubclass(pid[1], ModuleRecord)):
                raise ImportWeightsError(f"{self.source}: a module reference to an unknown class")
            return pid[1]
        if kind != "storage":
            raise ImportWeightsError(f"{self.source}: an unknown persistent reference {kind!r}")
        storage_type, key, numel = pid[1], str(pid[2]), int(pid[4])
        if not isinstance(storage_type, StorageType):
            raise ImportWeightsError(f"{self.source}: a storage of unknown type")
        if len(pid) > 5 and pid[5] is not None:
            raise ImportWeightsError(f"{self.source}: storage views are not supported")
        ref = self.storages.get(key)
        if ref is None:
            ref = self.storages[key] = StorageRef(key, storage_type.dtype, numel)
            if self.storage_data is not None:
                ref.data = self.storage_data(key)
        return ref


def _element_size(dtype: str) -> int:
    return {"float64": 8, "int64": 8, "float32": 4, "int32": 4, "float16": 2, "bfloat16": 2, "int16": 2}.get(dtype, 1)


def read_published(path: str | os.PathLike) -> Any:
    """The object a published torch file holds, with :class:`TensorRef` for tensors and
    :class:`ModuleRecord` for model objects; legacy and zip formats."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ImportWeightsError(f"{p}: cannot read ({exc.strerror or exc})") from None
    if raw[:4] == b"PK\x03\x04":
        return _read_zip(p, raw)
    return _read_legacy(p, raw)


def _read_legacy(p: Path, raw: bytes) -> Any:
    f = io.BytesIO(raw)
    try:
        magic = RestrictedUnpickler(f, str(p)).load()
        if magic != LEGACY_MAGIC:
            raise ImportWeightsError(f"{p}: not a torch file (neither a zip archive nor a legacy torch pickle)")
        protocol = RestrictedUnpickler(f, str(p)).load()
        if protocol != LEGACY_PROTOCOL:
            raise ImportWeightsError(f"{p}: legacy torch protocol {protocol!r}, graspbench reads {LEGACY_PROTOCOL}")
        info = RestrictedUnpickler(f, str(p)).load()  # sys info: byte order, type sizes
        if isinstance(info, dict) and info.get("little_endian") is False:
            raise ImportWeightsError(f"{p}: written on a big-endian machine, which graspbench does not read")
        unpickler = RestrictedUnpickler(f, str(p))
        obj = unpickler.load()
        keys = RestrictedUnpickler(f, str(p)).load()
    except ImportWeightsError:
        raise
    except Exception as exc:  # a truncated or foreign file: what the unpickler said, in one line
        raise ImportWeightsError(f"{p}: not a readable torch file ({type(exc).__name__}: {exc})") from None
    if not isinstance(keys, list):
        raise ImportWeightsError(f"{p}: not a torch file (its storage list is a {type(keys).__name__})")
    for key in keys:  # each storage: its element count (int64, little-endian), then its bytes
        ref = unpickler.storages.get(str(key))
        if ref is None:
            raise ImportWeightsError(f"{p}: data for storage {key!r}, which nothing refers to")
        numel = int.from_bytes(f.read(8), "little", signed=True)
        n = numel * _element_size(ref.dtype)
        ref.data = f.read(n)
        if numel != ref.numel or len(ref.data) != n:
            raise ImportWeightsError(f"{p}: storage {key!r} is truncated or of the wrong size")
    if f.read(1):
        raise ImportWeightsError(f"{p}: bytes after the last storage (a damaged file?)")
    return obj


def _read_zip(p: Path, raw: bytes) -> Any:
    try:
        z = zipfile.ZipFile(io.BytesIO(raw))
        pkl = [n for n in z.namelist() if n.endswith("/data.pkl")]
        if len(pkl) != 1:
            raise ImportWeightsError(f"{p}: a zip file without one data.pkl (not a torch file?)")
        prefix = pkl[0][: -len("data.pkl")]
        unpickler = RestrictedUnpickler(io.BytesIO(z.read(pkl[0])), str(p),
                                        storage_data=lambda key: z.read(f"{prefix}data/{key}"))
        return unpickler.load()
    except ImportWeightsError:
        raise
    except Exception as exc:
        raise ImportWeightsError(f"{p}: not a readable torch file ({type(exc).__name__}: {exc})") from None


def state_dict_of(obj: Any, source: str) -> dict[str, TensorRef]:
    """The flat state dict (``a.b.weight`` -> tensor) of a read file: a state dict as it is, a
    model object's parameters and buffers by its module tree."""
    if isinstance(obj, dict) and "state_dict" in obj and isinstance(obj["state_dict"], dict):
        obj = obj["state_dict"]  # a checkpoint dict around it
    if isinstance(obj, dict):
        bad = [k for k, v in obj.items() if not isinstance(v, TensorRef)]
        if bad:
            raise ImportWeightsError(f"{source}: entries that are not tensors: {', '.join(map(str, bad[:3]))}")
        return {str(k): v for k, v in obj.items()}
    if isinstance(obj, ModuleRecord):
        out: dict[str, TensorRef] = {}

        def entries(m, group: str) -> dict:
            d = getattr(m, group, None) or {}
            if not isinstance(d, dict):
                raise ImportWeightsError(f"{source}: a module whose {group} is a {type(d).__name__}")
            return d

        def walk(m: ModuleRecord, prefix: str, depth: int = 0) -> None:
            if depth > 64:
                raise ImportWeightsError(f"{source}: modules nested over 64 deep (a model that contains itself?)")
            for group in ("_parameters", "_buffers"):
                for k, v in entries(m, group).items():
                    if v is None:
                        continue
                    if not isinstance(v, TensorRef):
                        raise ImportWeightsError(f"{source}: {prefix}{k} is a {type(v).__name__}, not a tensor")
                    out[prefix + str(k)] = v
            for k, child in entries(m, "_modules").items():
                if child is None:
                    continue
                if not isinstance(child, ModuleRecord):
                    raise ImportWeightsError(f"{source}: {prefix}{k} is a {type(child).__name__}, not a module")
                walk(child, f"{prefix}{k}.", depth + 1)

        walk(obj, "")
        return out
    raise ImportWeightsError(f"{source}: holds a {type(obj).__name__}, neither a state dict nor a model")


@dataclass(frozen=True)
class PublishedNet:
    """How one network's published weights map onto graspbench's network and conventions."""

    net: str  # the importer's NET (``--net``)
    channels: str  # the input: "depth" or "rgbd"
    size: int  # the authors' input side (px), cropped at native resolution
    width_scale_px: float  # opening (px) of a width output of 1, as the authors trained it
    angle: str = "ccw"  # the authors' angle direction on screen
    renames: tuple[tuple[str, Any], ...] = ()  # (regex, replacement: a string or a function) on the authors' keys

    def graspbench_net(self, state: dict[str, TensorRef]) -> str:
        """The graspbench network (registry name) these weights are."""
        if self.net == "grconvnet":
            c = state.get("conv1.weight")
            width = c.size[0] if c is not None else None
            return {16: "grconvnet16", 32: "grconvnet"}.get(width, f"grconvnet with {width} channels")
        return self.net

    def rename(self, key: str) -> str:
        for pattern, repl in self.renames:
            key = re.sub(pattern, repl, key)
        return key


def _res_index(m: re.Match) -> str:
    return f"res.{int(m.group(1)) - 1}."


PUBLISHED: dict[str, PublishedNet] = {
    "ggcnn": PublishedNet("ggcnn", "depth", 300, 150.0),
    "ggcnn2": PublishedNet("ggcnn2", "depth", 300, 150.0),
    "grconvnet": PublishedNet("grconvnet", "rgbd", 224, 112.0, renames=((r"^res([1-9])\.", _res_index),)),
}


def sha256_of(path: str | os.PathLike) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def import_weights(source: str | os.PathLike, net: str, out: str | os.PathLike,
                   licence: str | os.PathLike | None = None) -> dict[str, Any]:
    """Write ``out``, a graspbench weights file of the published file ``source`` (network
    ``net``: a key of :data:`PUBLISHED`), and a copy of the ``licence`` file beside it; returns its
    metadata (no state dict)."""
    from graspbench.errors import require_torch
    from graspbench.learning.nets import build_net
    from graspbench.learning.training import save_torch_file
    from graspbench.learning.weights import WEIGHTS_FORMAT, WEIGHTS_VERSION

    torch = require_torch()
    if net not in PUBLISHED:
        raise ImportWeightsError(f"--net must be one of {', '.join(PUBLISHED)}, got {net!r}")
    spec = PUBLISHED[net]
    src = Path(source)
    obj = read_published(src)
    try:
        refs = state_dict_of(obj, str(src))
    except RecursionError:
        raise ImportWeightsError(f"{src}: a model that contains itself") from None
    name = spec.graspbench_net(refs)
    channels = spec.channels
    try:
        model = build_net(name, channels=channels, size=spec.size)
    except GraspbenchError:
        raise ImportWeightsError(f"{src}: {name} is not a network graspbench builds") from None
    ours = model.state_dict()
    state = {}
    for k, ref in refs.items():
        state[spec.rename(k)] = ref.tensor(torch)
    missing, extra = sorted(set(ours) - set(state)), sorted(set(state) - set(ours))
    if missing or extra:
        raise ImportWeightsError(f"{src}: not {name}'s tensors (missing {', '.join(missing[:3]) or 'none'}; "
                                 f"unexpected {', '.join(extra[:3]) or 'none'})")
    for k, v in ours.items():
        if tuple(state[k].shape) != tuple(v.shape):
            raise ImportWeightsError(f"{src}: {k} is {tuple(state[k].shape)}, {name} has {tuple(v.shape)}")
        state[k] = state[k].to(v.dtype)
    params = sum(int(state[k].numel()) for k, _ in model.named_parameters())
    expected = sum(p.numel() for p in model.parameters())
    if params != expected:
        raise ImportWeightsError(f"{src}: {params:,} parameters, {name} has {expected:,}")
    model.load_state_dict(state)  # loads exactly, or torch says why
    meta = {"format": WEIGHTS_FORMAT, "format_version": WEIGHTS_VERSION, "net": name,
            "input_spec": {"channels": channels, "size": spec.size, "multiple": model.spec.multiple},
            "epoch": None, "pick": "published", "val": None, "dtype": "float32",
            "frame": {"kind": "native"}, "view": "camera",
            "maps": {"angle": spec.angle, "width_scale_px": spec.width_scale_px},
            "provenance": {"source": src.name, "bytes": src.stat().st_size, "sha256": sha256_of(src),
                           "importer": f"graspbench import-weights {IMPORTER_VERSION}", "parameters": params}}
    if licence is not None and not Path(licence).is_file():
        raise ImportWeightsError(f"--licence {licence}: no such file (the published weights' licence goes beside them)")
    save_torch_file({**meta, "state_dict": {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}},
                    Path(out))
    if licence is not None:
        from graspbench._io import atomic_write

        text = Path(licence).read_bytes()
        atomic_write(Path(out).parent / Path(licence).name, lambda f: f.write(text))
    return meta
