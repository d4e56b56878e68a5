"""The training loop: overfitting a tiny batch, DVCLive logs, and bit-identical resumption."""

from __future__ import annotations

import csv
import dataclasses
import shutil

import pytest
import numpy as np
import torch
from torch.utils.data import Dataset

from model.disp_net import JointDisplacementNet, template_joints
from model.init_net import JointInitNet
from model.losses import disp_batch_loss, init_batch_loss
from model.model_io import load_model, save_model, torch_bytes
from model.train import TrainConfig, seed_everything, train
from pipeline.hand.layer import HandModel
from tests.oracle_models import oracle_inputs

TINY_INIT = dict(object_hidden=(16, 32), object_dim=16, hidden=(32, 32), dropout=0.1)


class WindowSet(Dataset):
    """Random windows in the batch interface (B windows of T frames)."""

    def __init__(self, n: int, frames: int = 4, points: int = 16, sphere_points: int = 8, seed: int = 0):
        g = torch.Generator().manual_seed(seed)
        self.items = []
        for _ in range(n):
            joints = torch.randn(frames, 21, 3, generator=g) * 0.03
            joints[:, 0] = 0
            init = joints + torch.randn(frames, 21, 3, generator=g) * 0.01
            init[:, 0] = 0
            self.items.append({
                "traj": torch.randn(frames, 252, generator=g),
                "cube": torch.randn(frames, points, 6, generator=g) * 0.05,
                "cube_valid": torch.rand(frames, generator=g) > 0.2,
                "joints": joints,
                "init_joints": init,
                "sphere": torch.randn(frames, 21, sphere_points, 6, generator=g) * 0.01,
                "sphere_mask": torch.rand(frames, 21, sphere_points, generator=g) > 0.3,
            })

    def __len__(self):
        return len(self.items)

    def __getitem__(self, i):
        return self.items[i]


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _init_net(seed=0):
    seed_everything(seed)
    return JointInitNet(**TINY_INIT)


def _weights(model):
    return [t.clone() for t in model.state_dict().values()]


def test_init_net_overfits_a_tiny_batch(tmp_path):
    config = TrainConfig(epochs=40, batch_size=2, lr=1e-2, t0=1000, eta_min=1e-2)
    model = _init_net()
    result = train(model, WindowSet(2), init_batch_loss, config, tmp_path, progress=False)
    losses = [h["train/loss"] for h in result.history]
    assert losses[-1] < losses[0] / 10


def test_disp_net_overfits_a_tiny_batch(tmp_path, open_hand):
    seed_everything(0)
    model = JointDisplacementNet(template_joints(HandModel(open_hand)), point_widths=(16, 32, 16),
                                 embed_widths=(16, 16), heads=2, blocks=1, ffn=32, dropout=0.0)
    # one step per epoch; the reference is the loss of zero displacement (the init noise)
    config = TrainConfig(epochs=300, batch_size=2, lr=3e-3, t0=1000, eta_min=3e-3)
    data = WindowSet(2)
    zero = float(torch.stack([((d["init_joints"] - d["joints"])[:, 1:] ** 2).mean() for d in data.items]).mean())
    result = train(model, data, disp_batch_loss, config, tmp_path, progress=False)
    assert result.history[-1]["train/loss"] < zero / 100


def _read_tsv(path):
    with open(path) as fh:
        return list(csv.DictReader(fh, delimiter="\t"))


def _killed_at_call(n: int):
    """init_batch_loss that raises ("killed") at its n-th call, as a run killed there."""
    calls = {"n": 0}

    def loss(model, batch):
        calls["n"] += 1
        if calls["n"] == n:
            raise RuntimeError("killed")
        return init_batch_loss(model, batch)

    return loss


def test_resume_after_interruption_is_bit_identical(tmp_path, open_hand_path):
    config = TrainConfig(epochs=4, batch_size=2, lr=1e-3, t0=2, eta_min=1e-4)
    data, val = WindowSet(6, seed=1), WindowSet(2, seed=2)
    reference = train(_init_net(), data, init_batch_loss, config, tmp_path / "ref", val_dataset=val, progress=False)

    with pytest.raises(RuntimeError, match="killed"):  # 3 batches + 1 validation batch per epoch: epoch 2, batch 2
        train(_init_net(), data, _killed_at_call(10), config, tmp_path / "run", val_dataset=val, progress=False)
    torch.manual_seed(1234)  # a new process: other global RNG state, other initial weights
    resumed = train(_init_net(seed=7), data, init_batch_loss, config, tmp_path / "run", val_dataset=val,
                    progress=False)
    assert all(torch.equal(a, b) for a, b in zip(_weights(reference.model), _weights(resumed.model)))
    assert resumed.history == reference.history
    rows = _read_tsv(tmp_path / "run" / "live" / "plots" / "metrics" / "train" / "loss.tsv")
    assert [int(r["step"]) for r in rows] == [0, 1, 2, 3]
    assert [float(r["loss"]) for r in rows] == [h["train/loss"] for h in reference.history]
    # and the model file the caller writes holds them
    loaded = load_model(save_model(resumed.model, tmp_path / "init.pt", oracle_inputs(resumed.model, open_hand_path))).net
    assert all(torch.equal(a, b) for a, b in zip(_weights(loaded), _weights(reference.model)))


def test_a_resumed_run_writes_the_bytes_of_an_uninterrupted_one(tmp_path):
    """A baseline's model file holds its settings and epoch history: resumed from a killed
    run's checkpoint, or from a finished one, the history must pickle to the same bytes (the
    same DVC hash) as the uninterrupted run's, not only compare equal. Pickle writes equal
    strings once only when they are one object, and a history read back from a checkpoint
    holds new string objects."""
    config = TrainConfig(epochs=3, batch_size=2, lr=1e-3, t0=3)
    data, val = WindowSet(6, seed=1), WindowSet(2, seed=2)

    def record(result):  # what save_baseline writes, weights aside
        return torch_bytes({"settings": dataclasses.asdict(config), "history": result.history})

    reference = record(train(_init_net(), data, init_batch_loss, config, tmp_path / "ref", val_dataset=val,
                             progress=False))
    with pytest.raises(RuntimeError, match="killed"):  # 3 batches + 1 validation batch per epoch: epoch 1, batch 2
        train(_init_net(), data, _killed_at_call(6), config, tmp_path / "run", val_dataset=val, progress=False)
    resumed = train(_init_net(), data, init_batch_loss, config, tmp_path / "run", val_dataset=val, progress=False)
    assert record(resumed) == reference
    finished = train(_init_net(), data, init_batch_loss, config, tmp_path / "run", val_dataset=val, progress=False)
    assert record(finished) == reference


def test_training_longer_continues_the_run(tmp_path):
    """Raising ``epochs`` resumes from the finished run's checkpoint; epochs missing from
    the logs are logged from the checkpoint's history."""
    data = WindowSet(4, seed=3)
    short = TrainConfig(epochs=2, batch_size=2, t0=2)
    long = TrainConfig(epochs=3, batch_size=2, t0=2)
    reference = train(_init_net(), data, init_batch_loss, long, tmp_path / "ref", progress=False)
    train(_init_net(), data, init_batch_loss, short, tmp_path / "run", progress=False)
    shutil.rmtree(tmp_path / "run" / "live")  # as if killed before the logs were written
    continued = train(_init_net(seed=5), data, init_batch_loss, long, tmp_path / "run", progress=False)
    assert all(torch.equal(a, b) for a, b in zip(_weights(reference.model), _weights(continued.model)))
    rows = _read_tsv(tmp_path / "run" / "live" / "plots" / "metrics" / "train" / "loss.tsv")
    assert [float(r["loss"]) for r in rows] == [h["train/loss"] for h in reference.history]


def test_checkpoint_with_other_settings_starts_over(tmp_path):
    data = WindowSet(4, seed=4)
    train(_init_net(), data, init_batch_loss, TrainConfig(epochs=2, batch_size=2, lr=1e-2), tmp_path / "run",
          progress=False)
    config = TrainConfig(epochs=2, batch_size=2, lr=1e-3)
    fresh = train(_init_net(), data, init_batch_loss, config, tmp_path / "ref", progress=False)
    rerun = train(_init_net(), data, init_batch_loss, config, tmp_path / "run", progress=False)
    assert rerun.history == fresh.history
    assert (tmp_path / "run" / "checkpoint.stale.pt").is_file()


def test_a_finished_checkpoint_of_other_code_is_not_resumed(tmp_path, monkeypatch):
    """After a code change DVC re-runs the stage: it must train anew, not hand back the old run."""
    import model.train as train_module

    data = WindowSet(4, seed=4)
    config = TrainConfig(epochs=2, batch_size=2, lr=1e-3)
    first = train(_init_net(), data, init_batch_loss, config, tmp_path / "run", progress=False)
    again = train(_init_net(seed=5), data, init_batch_loss, config, tmp_path / "run", progress=False)
    assert again.history == first.history and not (tmp_path / "run" / "checkpoint.stale.pt").exists()  # resumed
    monkeypatch.setattr(train_module, "code_fingerprint", lambda: "other code")
    calls = {"n": 0}

    def counting(model, batch):
        calls["n"] += 1
        return init_batch_loss(model, batch)

    train(_init_net(), data, counting, config, tmp_path / "run", progress=False)
    assert calls["n"] == 2 * 2 and (tmp_path / "run" / "checkpoint.stale.pt").is_file()   # 2 epochs x 2 batches


def test_the_code_fingerprint_follows_every_library_file(tmp_path):
    from model.train import code_fingerprint

    for rel in ("pipeline/a.py", "model/b.py", "stages/c.py"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text("x = 1\n")
    before = code_fingerprint(tmp_path)
    (tmp_path / "stages/c.py").write_text("x = 2\n")          # not library code
    assert code_fingerprint(tmp_path) == before
    (tmp_path / "model/b.py").write_text("x = 2\n")
    assert code_fingerprint(tmp_path) != before



@pytest.mark.parametrize("val_sign", [1.0, -3.0])
def test_select_best_returns_the_weights_of_the_lowest_val_loss(tmp_path, val_sign):
    train_set = WindowSet(6, seed=0)
    val_set = WindowSet(4, seed=1)
    for item in val_set.items:          # -3: targets the training pulls away from
        item["joints"] = item["joints"] * val_sign
    config = TrainConfig(epochs=3, batch_size=2, lr=1e-2, t0=3, select_best=True)
    start = _init_net()
    start_weights = _weights(start)
    loader = torch.utils.data.DataLoader(val_set, batch_size=2)
    start.eval()
    with torch.no_grad():
        start_loss = sum(float(init_batch_loss(start, b)) * len(b["traj"]) for b in loader) / len(val_set)
    result = train(_init_net(), train_set, init_batch_loss, config, tmp_path / "run", val_dataset=val_set,
                   progress=False)
    losses = [start_loss] + [h["val/loss"] for h in result.history]
    assert result.best_epoch == int(np.argmin(losses)) - 1
    if result.best_epoch == -1:
        expected = start_weights
    else:   # the same run stopped after the best epoch (training is deterministic)
        again = train(_init_net(), train_set, init_batch_loss,
                      TrainConfig(epochs=result.best_epoch + 1, batch_size=2, lr=1e-2, t0=3),
                      tmp_path / "again", val_dataset=val_set, progress=False)
        expected = _weights(again.model)
    for got, want in zip(_weights(result.model), expected):
        torch.testing.assert_close(got, want, rtol=0, atol=0)
