"""model.train under torchrun's environment: 2 CPU processes (gloo) reach the weights of one
process with the same global batch, and only rank 0 writes."""

from __future__ import annotations

import os
import socket

import pytest
import torch
import torch.multiprocessing as mp

from model.disp_net import JointDisplacementNet
from model.distributed import World, shard_bounds, shard_weight
from model.init_net import JointInitNet
from model.losses import disp_batch_loss, init_batch_loss
from model.train import TrainConfig, seed_everything, train
from tests.test_model_train import WindowSet

# 9 windows in batches of 4: 4, 4, 1; the last batch leaves rank 0 an empty shard (a stand-in
# sample weighted 0), so that path is trained too
CONFIG = TrainConfig(epochs=2, batch_size=4, lr=1e-2, t0=2, eta_min=1e-3, seed=3)
TEMPLATE = torch.linspace(-0.05, 0.05, 63).reshape(21, 3)


def _nets() -> dict:
    """Dropout 0: the ranks draw their own dropout masks, so only a net without dropout can
    equal the single process; the displacement net without its sensor leaves its point
    net unused (DDP must cope)."""
    seed_everything(0)
    init = JointInitNet(object_hidden=(16, 32), object_dim=16, hidden=(32, 32), dropout=0.0)
    seed_everything(1)
    disp = JointDisplacementNet(TEMPLATE, point_widths=(16, 32, 16), embed_widths=(16, 16), heads=2, blocks=1,
                                ffn=32, dropout=0.0, use_sensor=False)
    return {"init": (init, init_batch_loss), "disp": (disp, disp_batch_loss)}


def _train_all(out_dir) -> dict:
    result = {}
    for name, (net, loss) in _nets().items():
        r = train(net, WindowSet(9), loss, CONFIG, out_dir / name, val_dataset=WindowSet(5, seed=1), progress=False)
        result[name] = ({k: v.clone() for k, v in r.model.state_dict().items()}, r.history)
    return result


def _rank(rank: int, port: int, root) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), WORLD_SIZE="2", RANK=str(rank),
                      LOCAL_RANK=str(rank))
    torch.set_num_threads(1)
    result = _train_all(root / f"rank{rank}")  # each rank its own folder: rank 1's must stay empty
    if rank == 0:
        torch.save(result, root / "ddp.pt")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_shards_cut_each_batch_and_weigh_to_the_batch_mean():
    assert shard_bounds(4, 2) == [0, 2, 4] and shard_bounds(3, 2) == [0, 1, 3] and shard_bounds(1, 2) == [0, 0, 1]
    # weight * shard mean, averaged over the ranks = the batch mean
    assert [shard_weight(3, World(r, 2)) for r in (0, 1)] == [2 / 3, 4 / 3]
    assert [shard_weight(1, World(r, 2)) for r in (0, 1)] == [0.0, 2.0]


@pytest.mark.usefixtures("one_torch_thread")
def test_two_gloo_processes_reach_the_single_process_weights(tmp_path, monkeypatch):
    for var in ("WORLD_SIZE", "RANK", "LOCAL_RANK"):
        monkeypatch.delenv(var, raising=False)
    single = _train_all(tmp_path / "single")
    mp.start_processes(_rank, args=(_free_port(), tmp_path), nprocs=2, start_method="spawn", join=True)
    ddp = torch.load(tmp_path / "ddp.pt", weights_only=False)
    for name in ("init", "disp"):
        (w1, h1), (w2, h2) = single[name], ddp[name]
        assert w1.keys() == w2.keys()
        start = dict(_nets()[name][0].state_dict())
        assert any(not torch.equal(w1[k], start[k]) for k in w1)        # it trained
        for k in w1:
            torch.testing.assert_close(w2[k], w1[k], rtol=0, atol=1e-5)
        for a, b in zip(h1, h2):
            assert a["train/loss"] == pytest.approx(b["train/loss"], rel=1e-5)
            assert a["val/loss"] == pytest.approx(b["val/loss"], rel=1e-5)
    assert (tmp_path / "rank0" / "init" / "checkpoint.pt").is_file()
    assert (tmp_path / "rank0" / "disp" / "live").is_dir()
    assert not (tmp_path / "rank1").exists()                           # rank 1 wrote nothing
