"""Checkpoint and policy files (``skysep.agents.checkpoint``) against what a wrong implementation
would get wrong: the digest recomputed by hand, numpy arrays and tensors that need grad saved as
plain tensors, a file that would run code refused even where the environment asks torch to
unpickle freely, torch's warnings kept off the terminal (and only its UserWarnings), and every
refusal as its exact line (the mutation check's survivors of issue 30)."""

from __future__ import annotations

import hashlib
import json
import pickle
import warnings

import numpy as np
import pytest
import torch

from skysep.agents import checkpoint


def _by_hand(meta_text: str, tensors: dict) -> str:
    h = hashlib.sha256(meta_text.encode("utf-8"))
    for k in sorted(tensors):
        t = tensors[k].contiguous()
        h.update(b"\0" + k.encode() + b"\0" + str(t.dtype).encode() + b"\0" + str(tuple(t.shape)).encode() + b"\0")
        h.update(t.numpy().tobytes())
    return h.hexdigest()


def test_the_digest_is_sha256_of_the_metadata_and_every_tensor_in_name_order():
    tensors = {
        "b.w": torch.arange(6, dtype=torch.float32).reshape(2, 3).t(),  # not contiguous
        "a.empty": torch.zeros(0, dtype=torch.int64),
        "c.flag": torch.tensor([True, False]),
        "d.scalar": torch.tensor(3.5, dtype=torch.float64),
    }
    meta = json.dumps({"kind": "dgn", "ünïcode": "é"})
    assert checkpoint.digest(meta, tensors) == _by_hand(meta, tensors)
    # each part counts: a name, a dtype, a shape, a byte, the metadata
    assert checkpoint.digest(meta, {**tensors, "a.empty": torch.zeros(0, dtype=torch.int32)}) != _by_hand(meta, tensors)
    assert checkpoint.digest(meta, {**tensors, "a.empty": torch.zeros((0, 1), dtype=torch.int64)}) != _by_hand(
        meta, tensors
    )
    assert checkpoint.digest(meta + " ", tensors) != _by_hand(meta, tensors)


def test_save_writes_plain_tensors_from_arrays_and_from_tensors_that_need_grad(tmp_path):
    layer = torch.nn.Linear(3, 2)  # parameters require grad: numpy() of them would fail
    arr = np.arange(12, dtype=np.float32).reshape(3, 4)[:, ::2]  # a non-contiguous array
    checkpoint.save(tmp_path / "c.pt", {"w": layer.weight, "arr": arr, "i": np.array([1, 2], np.int64)}, {"x": 1})
    tensors, meta = checkpoint.load(tmp_path / "c.pt")
    assert meta == {"x": 1}
    assert not tensors["w"].requires_grad and torch.equal(tensors["w"], layer.weight.detach())
    assert tensors["arr"].dtype == torch.float32 and torch.equal(tensors["arr"], torch.from_numpy(arr.copy()))
    assert tensors["i"].dtype == torch.int64 and tensors["i"].tolist() == [1, 2]


def test_a_file_written_on_a_gpu_machine_loads_on_a_cpu_only_one(tmp_path, monkeypatch):
    """torch records each storage's device; a policy saved from CUDA tensors (a hand-made file, or
    another tool's) names ``cuda:0``, which a CPU-only torch refuses unless mapped to the CPU. The
    file is written with torch's own device tag patched, as a GPU machine writes it."""
    import torch.serialization as serialization

    tensors = {"w": torch.arange(4, dtype=torch.float32)}
    meta = json.dumps({"kind": "dgn"})
    payload = {"format": checkpoint.FORMAT, "version": 2, "meta": meta, "tensors": tensors}
    payload["digest"] = checkpoint.digest(meta, tensors)
    with monkeypatch.context() as m:
        m.setattr(serialization, "location_tag", lambda storage: "cuda:0")
        torch.save(payload, tmp_path / "gpu.pt")
    assert b"cuda:0" in (tmp_path / "gpu.pt").read_bytes()
    got, meta_back = checkpoint.load(tmp_path / "gpu.pt")
    assert got["w"].device.type == "cpu" and got["w"].tolist() == [0.0, 1.0, 2.0, 3.0] and meta_back == {"kind": "dgn"}


class _RunsCode:
    def __reduce__(self):
        import os

        return (os.mkdir, (str(_RunsCode.target),))


def test_a_file_that_would_run_code_is_refused_even_when_the_environment_asks_torch_to_unpickle(tmp_path, monkeypatch):
    """``TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD=1`` turns torch.load's default to full unpickling; only an
    explicit ``weights_only=True`` keeps a hostile file from running code."""
    _RunsCode.target = tmp_path / "pwned"
    bad = tmp_path / "bad.pt"
    torch.save({"format": checkpoint.FORMAT, "version": 2, "tensors": {}, "meta": "{}", "x": _RunsCode()}, bad)
    monkeypatch.setenv("TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD", "1")
    with pytest.raises(ValueError, match=r"bad\.pt: not a skysep checkpoint or policy file \(UnpicklingError: "):
        checkpoint.load(bad)
    assert not _RunsCode.target.exists()


def test_torch_user_warnings_during_load_stay_off_the_terminal_and_other_warnings_do_not(tmp_path, monkeypatch):
    checkpoint.save(tmp_path / "c.pt", {"w": torch.ones(2)}, {"k": 1})
    real = torch.load

    def noisy(*args, **kwargs):
        warnings.warn("torch's note on a foreign pickle", UserWarning, stacklevel=2)
        warnings.warn("this torch API will change", FutureWarning, stacklevel=2)
        return real(*args, **kwargs)

    monkeypatch.setattr(torch, "load", noisy)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        tensors, meta = checkpoint.load(tmp_path / "c.pt")
    assert meta == {"k": 1} and tensors["w"].tolist() == [1.0, 1.0]
    assert [w.category for w in seen] == [FutureWarning]


@pytest.mark.parametrize(
    "message, shown",
    [
        ("x" * 300, "x" * 200),  # the first line, cut at 200 characters
        ("first line\nsecond line\nthird", "first line"),
        ("", ""),
        ("one line only", "one line only"),
    ],
)
def test_a_file_torch_cannot_read_is_one_line_with_torchs_first_line(tmp_path, monkeypatch, message, shown):
    (tmp_path / "c.pt").write_bytes(b"\x00" * 16)

    def fails(*args, **kwargs):
        raise RuntimeError(message)

    monkeypatch.setattr(torch, "load", fails)
    with pytest.raises(ValueError) as info:
        checkpoint.load(tmp_path / "c.pt")
    assert str(info.value) == f"{tmp_path / 'c.pt'}: not a skysep checkpoint or policy file (RuntimeError: {shown})"


def _payload(path, **fields):
    torch.save(fields, path)
    return path


def test_every_refusal_of_a_damaged_file_is_its_own_exact_line(tmp_path):
    p = tmp_path / "c.pt"
    fmt = checkpoint.FORMAT

    def refused(match_text: str, **fields):
        with pytest.raises(ValueError) as info:
            checkpoint.load(_payload(p, **fields))
        assert str(info.value) == f"{p}: {match_text}", str(info.value)

    # a header of another format, even with a tensors table, is not ours
    refused(f"not a skysep checkpoint or policy file (no {fmt!r} header)", format="other", version=2, tensors={})
    refused(f"not a skysep checkpoint or policy file (no {fmt!r} header)", format=fmt, version=2, tensors=[])
    refused("checkpoint version 3, this skysep reads 1, 2", format=fmt, version=3, tensors={}, meta="{}")
    refused("checkpoint version True, this skysep reads 1, 2", format=fmt, version=True, tensors={}, meta="{}")
    refused("unreadable metadata (not JSON text)", format=fmt, version=1, tensors={}, meta={"a": 1})
    bad_json = "{not json"
    with pytest.raises(ValueError) as info:
        checkpoint.load(
            _payload(p, format=fmt, version=2, tensors={}, meta=bad_json, digest=checkpoint.digest(bad_json, {}))
        )
    assert str(info.value).startswith(f"{p}: unreadable metadata (Expecting property name enclosed in double quotes")
    refused("unreadable metadata (a JSON list, expected an object)", format=fmt, version=1, tensors={}, meta="[1]")


def test_weights_of_another_network_name_the_first_missing_entry_and_a_shape_mismatch():
    net = torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.Linear(4, 2))
    full = checkpoint.module_tensors(net, "actor.")
    one_missing = {k: v for k, v in full.items() if k != "actor.1.bias"}
    with pytest.raises(ValueError) as info:
        checkpoint.load_module_state(net, one_missing, "actor.", "p.pt")
    assert str(info.value) == "p.pt: no weights for actor.1.bias (a different network?)"
    two_missing = {k: v for k, v in full.items() if not k.startswith("actor.1.")}
    with pytest.raises(ValueError) as info:
        checkpoint.load_module_state(net, two_missing, "actor.", "p.pt")
    assert str(info.value) == "p.pt: no weights for actor.1.bias (a different network?)"  # the first, sorted
    wide = {**full, "actor.0.weight": torch.zeros(5, 3)}
    with pytest.raises(ValueError) as info:
        checkpoint.load_module_state(net, wide, "actor.", "p.pt")
    assert str(info.value) == (
        "p.pt: actor.0.weight has shape (5, 3), the network needs (4, 3) "
        "(trained with another observation size or architecture)"
    )


class _CountingSGD(torch.optim.SGD):
    """An optimiser whose state holds a plain Python number besides its tensors."""

    def step(self, closure=None):
        super().step(closure)
        for p in self.param_groups[0]["params"]:
            self.state[p]["count"] = self.state[p].get("count", 0) + 1


def test_optimizer_state_is_saved_as_tensors_only_without_torch_copy_warnings():
    net = torch.nn.Linear(2, 1)
    opt = _CountingSGD(net.parameters(), lr=0.1, momentum=0.9)
    net(torch.ones(1, 2)).sum().backward()
    opt.step()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # torch.tensor(a_tensor) warns: a tensor must be passed through
        out = checkpoint.optimizer_tensors(opt, "opt.")
    assert set(out) == {"opt.0.momentum_buffer", "opt.0.count", "opt.1.momentum_buffer", "opt.1.count"}
    assert all(torch.is_tensor(v) for v in out.values()) and int(out["opt.0.count"]) == 1
    assert out["opt.0.momentum_buffer"] is opt.state_dict()["state"][0]["momentum_buffer"] or torch.equal(
        out["opt.0.momentum_buffer"], opt.state_dict()["state"][0]["momentum_buffer"]
    )


def test_optimizer_state_of_another_network_is_refused_with_the_optimisers_name():
    net = torch.nn.Linear(2, 1)
    opt = torch.optim.Adam(net.parameters())
    net(torch.ones(1, 2)).sum().backward()
    opt.step()
    t = checkpoint.optimizer_tensors(opt, "actor_opt.")
    partial = {k: v for k, v in t.items() if not k.startswith("actor_opt.1.")}
    fresh = torch.optim.Adam(torch.nn.Linear(2, 1).parameters())
    with pytest.raises(ValueError) as info:
        checkpoint.load_optimizer(fresh, partial, "actor_opt.", "c.pt")
    assert str(info.value) == "c.pt: optimiser actor_opt state does not match the network"
    checkpoint.load_optimizer(fresh, t, "actor_opt.", "c.pt")  # the whole state loads
    assert torch.equal(fresh.state_dict()["state"][1]["exp_avg"], opt.state_dict()["state"][1]["exp_avg"])


def test_pickle_of_the_hostile_object_would_really_run_code(tmp_path):
    """The hostile file above is a real threat: plain unpickling runs it (the test's premise)."""
    _RunsCode.target = tmp_path / "ran"
    pickle.loads(pickle.dumps(_RunsCode()))
    assert _RunsCode.target.is_dir()
