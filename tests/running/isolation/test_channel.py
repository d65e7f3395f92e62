"""The wire between a worker and a policy's host: observations through shared memory bit for bit,
answers as plain numbers that the trial reads as it reads the policy's own, and every answer not
of an answer's form refused."""

from __future__ import annotations

import errno
import json
import mmap
import os
import socket

import numpy as np
import pytest

from graspbench.observation import ObjectTruth, Observation
from graspbench.policies.api import ImageGrasp, PoseGrasp
from graspbench.running.isolation import channel
from graspbench.trial.targets import InvalidPrediction, to_world


def _observation(h=48, w=64, truth=True) -> Observation:
    rng = np.random.default_rng(3)
    gt = (ObjectTruth("box", "box", rng.normal(size=3), rng.normal(size=4), (rng.normal(size=(8, 3)),
                                                                            rng.normal(size=(5, 3))),
                      np.float64(0.2), 0.7),) if truth else None
    K = np.array([[60.0, 0, w / 2], [0, 60.0, h / 2], [0, 0, 1]])
    T = np.eye(4)
    T[:3, 3] = [0.5, 0.0, 0.6]
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    return Observation(rgb=rng.integers(0, 255, (h, w, 3), dtype=np.uint8),
                       depth=rng.uniform(0.5, 0.6, (h, w)).astype(np.float32), K=K, T_world_camera=T,
                       table_height=0.0, workspace_min=np.array([0.3, -0.2, 0.0]),
                       workspace_max=np.array([0.7, 0.2, 0.3]), gripper_max_width=np.float64(0.085),
                       ground_truth=gt)


def _same(a: Observation, b: Observation) -> None:
    for f in ("rgb", "depth", "K", "T_world_camera", "workspace_min", "workspace_max"):
        x, y = getattr(a, f), getattr(b, f)
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), f
    for f in ("table_height", "gripper_max_width"):
        assert type(getattr(a, f)) is type(getattr(b, f)) and getattr(a, f) == getattr(b, f), f
    assert (a.ground_truth is None) == (b.ground_truth is None)
    for s, t in zip(a.ground_truth or (), b.ground_truth or ()):
        assert (s.name, s.category, s.friction) == (t.name, t.category, t.friction)
        assert type(s.mass_kg) is type(t.mass_kg) and s.mass_kg == t.mass_kg
        assert s.position.tobytes() == t.position.tobytes() and s.quat_wxyz.tobytes() == t.quat_wxyz.tobytes()
        assert [p.tobytes() for p in s.parts] == [p.tobytes() for p in t.parts]


def test_an_observation_crosses_the_shared_memory_bit_for_bit_and_the_region_grows():
    shared = channel.SharedObservations(size=4096)
    reader = channel.ObservationReader(shared.reader_fd())
    try:
        for obs in (_observation(), _observation(120, 160, truth=False), _observation()):
            header = json.loads(json.dumps(shared.write(obs)))  # as the request carries it
            _same(obs, reader.read(header))
        assert shared.size >= 120 * 160 * 7
    finally:
        shared.close()


def test_the_hosts_view_of_the_region_can_neither_change_nor_shrink_it():
    shared = channel.SharedObservations()
    fd = shared.reader_fd()
    try:
        with pytest.raises(OSError) as exc:
            os.ftruncate(fd, 0)
        assert exc.value.errno in (errno.EBADF, errno.EINVAL, errno.EPERM)
        with pytest.raises(OSError):
            os.write(fd, b"x")
        with pytest.raises(OSError):  # not even through a writable descriptor: sealed against shrinking
            os.ftruncate(os.open(f"/proc/self/fd/{shared.fd}", os.O_RDWR), 0)
        with pytest.raises((OSError, PermissionError)):
            mmap.mmap(fd, shared.size)  # read-write mapping of a read-only descriptor
    finally:
        os.close(fd)
        shared.close()


def _round_trip(candidates):
    return channel.decode_grasps(json.loads(json.dumps(channel.encode_grasps(candidates))))


def _why(grasp, obs) -> str:
    try:
        to_world(grasp, obs)
    except InvalidPrediction as exc:
        return str(exc)
    return "valid"


def test_grasps_travel_bit_for_bit_and_bad_ones_are_refused_by_the_trial_in_the_same_words():
    obs = _observation(truth=False)
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [0.5, 0.01, 0.05]
    good = [ImageGrasp(31.123456789, 20.5, 0.1 + 1e-15, 12.0, np.float32(0.3)), PoseGrasp(T, 0.04, 0.9)]
    back = _round_trip(good)
    assert [to_world(g, obs).T_world_tcp.tobytes() for g in back] == [to_world(g, obs).T_world_tcp.tobytes()
                                                                       for g in good]
    bad = [ImageGrasp(float("nan"), 1.0, 0.0, 10.0), ImageGrasp("3", 1.0, 0.0, 10.0), ImageGrasp(True, 1, 0, 9),
           ImageGrasp(3.0, 1.0, 0.0, 10.0, quality=2.0), PoseGrasp(np.eye(3), 0.05), PoseGrasp(np.zeros((9, 9)), 0.05),
           PoseGrasp(np.diag([1.0, 1.0, -1.0, 1.0]), 0.05), PoseGrasp(object(), 0.05), PoseGrasp(T, float("inf")),
           ("a", "tuple"), None]
    back = _round_trip(bad)
    assert [_why(g, obs) for g in back] == [_why(g, obs) for g in bad]
    assert "u is not finite (nan)" in _why(back[0], obs) and "got str" in _why(back[1], obs)
    assert "must be 4x4, got shape (9, 9)" in _why(back[5], obs)
    for returned in ("text", b"bytes", np.array(1.0), 7):  # not a list of grasps: the trial says what it is
        assert type(_round_trip(returned)).__name__ == type(returned).__name__
    assert _round_trip(None) == [] and _round_trip(iter(good[:1])) == good[:1]


@pytest.mark.parametrize("answer, needle", [
    ([], "not a map"),
    ({"grasps": [["image", 1, 2, 3, 4]]}, "candidate 1"),
    ({"grasps": [["image", 1, 2, 3, 4, True]]}, "holds bool"),
    ({"grasps": [["image", 1, 2, 3, 4, "5"]]}, "holds str"),
    ({"grasps": [["pose", {"shape": [4, 4], "values": [0.0] * 15}, 0.05, 1.0]]}, "do not fill its shape"),
    ({"grasps": [["pose", {"shape": [2, 2], "values": None}, 0.05, 1.0]]}, "without its values"),
    ({"grasps": [["pose", {"shape": [4, 4], "values": [[0.0]] * 16}, 0.05, 1.0]]}, "pose entry holds list"),
    ({"grasps": [["other", "os.system('x')"]]}, "not a Python identifier"),
    ({"grasps": [["image", 1, 2, 3, 4, 1]] * (channel.MAX_CANDIDATES + 1)}, "more than the"),
    ({"grasps": [], "more": 1}, "without its list"),
])
def test_an_answer_not_of_an_answers_form_is_refused(answer, needle):
    with pytest.raises(channel.InvalidAnswer, match=needle):
        channel.decode_grasps(answer)


def test_a_message_is_length_framed_json_and_a_broken_one_is_refused():
    a, b = socket.socketpair()
    try:
        channel.send(a, {"x": [1.5, float("nan")]})
        got = channel.receive(b)
        assert got["x"][0] == 1.5 and np.isnan(got["x"][1])
        a.sendall((channel.MAX_MESSAGE_BYTES + 1).to_bytes(4, "big"))
        with pytest.raises(channel.ChannelError, match="over the"):
            channel.receive(b)
        a.sendall((5).to_bytes(4, "big") + b"\x80abcd")
        with pytest.raises(channel.ChannelError, match="not JSON"):
            channel.receive(b)
        deep = b"[" * 100_000
        a.sendall(len(deep).to_bytes(4, "big") + deep)
        with pytest.raises(channel.ChannelError, match="not JSON"):
            channel.receive(b)
        a.close()
        with pytest.raises(EOFError):
            channel.receive(b)
    finally:
        a.close()
        b.close()
