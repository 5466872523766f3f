"""Replay for training (crossgrasp.training.replay): the stratified TorchRL `Sampler`, views over one storage, the
demo-seeded pair of buffers, and their saved copies (round trip, damaged copies refused)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers.samplers import RandomSampler

from crossgrasp.training.replay import DemoSeededReplay, StratifiedSampler, is_stop, is_terminal, transition_bytes


def _transitions(n: int, terminal_every: int, tag: float, *, stop_every: int = 0, start: int = 0) -> TensorDict:
    """`n` rows: ``x`` = `tag`, ``row`` = start, start + 1, ...; every `terminal_every`-th terminal, every
    `stop_every`-th (0: none) with a positive stop value (the action's last coordinate)."""
    term = torch.zeros(n, 1, dtype=torch.bool)
    term[terminal_every - 1 :: terminal_every] = True
    action = torch.full((n, 3), -1.0)
    if stop_every:
        action[stop_every - 1 :: stop_every, -1] = 1.0
    return TensorDict(
        {
            "x": torch.full((n, 1), tag),
            "row": torch.arange(start, start + n)[:, None],
            "action": action,
            "next": {"terminated": term},
        },
        [n],
    )


def _buffer(capacity: int, sampler) -> TensorDictReplayBuffer:
    return TensorDictReplayBuffer(storage=LazyTensorStorage(capacity), sampler=sampler)


# -- StratifiedSampler ---------------------------------------------------------------------------------------------
def test_stratified_sampler_draws_its_share_from_the_stratum_and_is_uniform_without_one():
    rb = _buffer(500, StratifiedSampler(is_terminal, 0.25))
    rb.extend(_transitions(400, 50, 0.0))  # 8 terminal rows of 400
    members = rb.sampler.members(rb.storage)
    assert torch.equal(members, torch.arange(49, 400, 50))
    torch.manual_seed(3)
    index = rb.sample(40)["index"]
    k = round(40 * 0.25)
    # B - k uniform draws from the whole storage, then k from the stratum, with torch's RNG, in that order
    torch.manual_seed(3)
    uniform = torch.randint(0, 400, (40 - k,))
    expected = torch.cat([uniform, members[torch.randint(len(members), (k,))]])
    assert torch.equal(index, expected)
    assert bool(torch.isin(index[-k:], members).all())
    # over many batches: the stratum's share is k / B plus the uniform draws' own 2 %
    torch.manual_seed(0)
    batch = rb.sample(8000)
    share = float(batch["next", "terminated"].float().mean())
    assert 0.25 <= share < 0.25 + 0.03, share
    # an empty stratum: all B uniformly (what torch.randint draws)
    empty = _buffer(500, StratifiedSampler(is_terminal, 0.5))
    empty.extend(_transitions(400, 1000, 0.0))
    assert len(empty.sampler.members(empty.storage)) == 0
    torch.manual_seed(5)
    drawn = empty.sample(40)["index"]
    torch.manual_seed(5)
    assert torch.equal(drawn, torch.randint(0, 400, (40,)))
    with pytest.raises(ValueError, match=r"share of a batch must be in \[0, 1\), got 1.0"):
        StratifiedSampler(is_terminal, 1.0)
    with pytest.raises(RuntimeError, match="empty"):
        _buffer(10, StratifiedSampler(is_terminal, 0.5)).sample(4)


@pytest.mark.parametrize("terminal_every", [50, 1000])  # with a stratum, and without
def test_stratified_sampler_with_share_zero_draws_what_torchrls_random_sampler_draws(terminal_every):
    ours, theirs = _buffer(300, StratifiedSampler(is_terminal, 0.0)), _buffer(300, RandomSampler())
    for rb in (ours, theirs):
        rb.extend(_transitions(250, terminal_every, 0.0))
    for seed, batch_size in ((0, 1), (1, 16), (2, 257)):
        torch.manual_seed(seed)
        a = ours.sample(batch_size)["index"]
        torch.manual_seed(seed)
        b = theirs.sample(batch_size)["index"]
        assert torch.equal(a, b), (seed, batch_size)


def test_a_view_over_the_same_storage_sees_the_rows_written_through_the_main_buffer():
    main = _buffer(100, StratifiedSampler(is_terminal, 0.0))
    view = TensorDictReplayBuffer(storage=main.storage, sampler=StratifiedSampler(is_stop, 0.5))
    main.extend(_transitions(20, 1000, 0.0))  # no stop yet
    assert len(view) == 20 and len(view.sampler.members(view.storage)) == 0
    torch.manual_seed(0)
    assert int(is_stop(view.sample(16)).sum()) == 0  # uniform: nothing to draw from
    main.extend(_transitions(20, 1000, 1.0, stop_every=5, start=20))  # rows 24, 29, 34, 39 stop
    assert torch.equal(view.sampler.members(view.storage), torch.tensor([24, 29, 34, 39]))
    batch = view.sample(16)
    assert len(batch) == 16 and bool(is_stop(batch[-8:]).all())  # round(16 x 0.5) drawn from the stops
    assert torch.equal(batch["row"][:, 0], batch["index"])  # the rows the view reads are the main buffer's


def test_after_the_buffer_wraps_around_the_stratum_is_the_new_rows():
    """A small buffer written past its capacity (TorchRL's round-robin writer overwrites the oldest rows): the
    stratum is re-read for the overwritten rows, in the buffer itself and in the demo buffer's cloning view."""
    rb = DemoSeededReplay(env_capacity=10, demo_capacity=10, terminal_share=0.5, stop_share=0.5)
    rb.extend(_transitions(10, 1, 0.0))  # all 10 terminal
    assert len(rb.env.sampler.members(rb.env.storage)) == 10
    rb.extend(_transitions(4, 1000, 0.0, start=10))  # rows 0-3 overwritten by non-terminal ones
    assert len(rb.env) == 10
    assert torch.equal(rb.env.sampler.members(rb.env.storage), torch.arange(4, 10))
    rb.extend(_transitions(10, 1000, 0.0, start=14))  # all overwritten: no terminal row left
    assert len(rb.env.sampler.members(rb.env.storage)) == 0
    torch.manual_seed(0)
    assert not bool(rb.sample(8)["next", "terminated"].any())  # uniform, and nothing terminal to find
    # the demo buffer and its view for cloning batches (stop steps), written past capacity too
    rb.extend_demos(_transitions(10, 1000, 1.0, stop_every=1))  # all stop
    assert len(rb.demo_stops.sampler.members(rb.demo.storage)) == 10
    rb.extend_demos(_transitions(6, 2, 1.0, start=10))  # rows 0-5: no stop, rows 1, 3, 5 terminal
    assert torch.equal(rb.demo_stops.sampler.members(rb.demo.storage), torch.arange(6, 10))
    assert torch.equal(rb.demo.sampler.members(rb.demo.storage), torch.tensor([1, 3, 5]))
    batch = rb.sample_demos(8)
    assert bool(is_stop(batch[-4:]).all()) and bool((batch["row"][-4:, 0] < 10).all())


# -- DemoSeededReplay ----------------------------------------------------------------------------------------------
def test_demo_seeded_replay_samples_in_proportion_and_round_trips(tmp_path):
    rb = DemoSeededReplay(env_capacity=200, demo_capacity=100)
    with pytest.raises(RuntimeError, match="empty"):
        rb.sample(4)
    rb.extend_demos(TensorDict({"x": torch.ones(60, 3), "y": torch.zeros(60, dtype=torch.int64)}, [60]))
    assert int(rb.sample(10)["x"][:, 0].sum()) == 10  # only demos so far
    rb.extend(TensorDict({"x": torch.zeros(140, 3), "y": torch.ones(140, dtype=torch.int64)}, [140]))
    batch = rb.sample(50)
    assert int(batch["x"][:, 0].sum()) == 15  # 50 x 60 / 200
    assert transition_bytes(batch) == 3 * 4 + 8  # the sampler's "index" is not stored, so not counted
    rb.save(tmp_path / "rb")
    rb.save(tmp_path / "rb")  # replacing an older copy
    again = DemoSeededReplay(env_capacity=200, demo_capacity=100)
    again.load(tmp_path / "rb")
    assert len(again.env) == 140 and len(again.demo) == 60
    assert torch.equal(again.demo.storage[:60]["x"], rb.demo.storage[:60]["x"])
    bigger = DemoSeededReplay(env_capacity=500, demo_capacity=80)  # other capacities that hold the data
    bigger.load(tmp_path / "rb")
    assert len(bigger.env) == 140 and torch.equal(bigger.env.storage[:140]["x"], rb.env.storage[:140]["x"])
    small = DemoSeededReplay(env_capacity=10, demo_capacity=100)
    with pytest.raises(ValueError, match="more than"):
        small.load(tmp_path / "rb")
    with pytest.raises(FileNotFoundError, match="not a saved"):
        again.load(tmp_path / "nothing")


def test_terminal_share_draws_that_share_of_each_buffers_part_from_its_terminal_transitions():
    rb = DemoSeededReplay(env_capacity=4000, demo_capacity=1000, terminal_share=0.25)
    rb.extend_demos(_transitions(1000, 100, 1.0))  # 10 terminal transitions of 1000
    rb.extend(_transitions(3000, 200, 0.0))  # 15 of 3000
    assert torch.equal(rb.demo.sampler.members(rb.demo.storage), torch.arange(99, 1000, 100))
    assert len(rb.env.sampler.members(rb.env.storage)) == 15
    plain = DemoSeededReplay(env_capacity=4000, demo_capacity=1000)  # terminal_share 0: uniform
    plain.extend_demos(_transitions(1000, 100, 1.0))
    plain.extend(_transitions(3000, 200, 0.0))
    torch.manual_seed(0)
    assert float(plain.sample(4000)["next", "terminated"].float().mean()) < 0.02  # ~0.6 %: uniform sampling
    batch = rb.sample(4000)
    demo, env = batch["x"][:, 0] == 1, batch["x"][:, 0] == 0
    assert int(demo.sum()) == 1000  # the split between the buffers is unchanged (4000 x 1000 / 4000)
    # a quarter of each part is terminal, plus the uniform draws' own ~1 %
    for part in (demo, env):
        share = float(batch["next", "terminated"][part].float().mean())
        assert 0.25 <= share < 0.25 + 0.03, share
    assert batch["index"].shape == (4000,)
    assert torch.equal(rb.demo.storage[batch["index"][demo]]["next", "terminated"], batch["next", "terminated"][demo])
    none = DemoSeededReplay(env_capacity=10, demo_capacity=10, terminal_share=0.5)
    none.extend(_transitions(10, 100, 0.0))  # no terminal transition: uniform sampling
    assert not bool(none.sample(8)["next", "terminated"].any())
    with pytest.raises(ValueError, match=r"\[0, 1\), got 1.0"):
        DemoSeededReplay(env_capacity=10, demo_capacity=10, terminal_share=1.0)


def test_cloning_batches_draw_their_stop_share_from_the_demos_only():
    rb = DemoSeededReplay(env_capacity=100, demo_capacity=200, stop_share=0.25)
    with pytest.raises(RuntimeError, match="demo buffer is empty"):
        rb.sample_demos(8)
    rb.extend(_transitions(100, 1000, 0.0, stop_every=1))  # env transitions that stop: never in a cloning batch
    rb.extend_demos(_transitions(200, 1000, 1.0, stop_every=100))  # 2 stop steps of 200
    torch.manual_seed(0)
    batch = rb.sample_demos(64)
    assert len(batch) == 64 and bool((batch["x"] == 1.0).all())
    assert bool(is_stop(batch[-16:]).all())  # round(64 x 0.25)
    assert rb.sizes() == {"env": 100, "demo": 200}


@pytest.mark.parametrize("memmap", [False, True], ids=["ram", "memmap"])
def test_a_saved_replay_round_trips_and_keeps_its_strata(tmp_path, memmap):
    mm = (lambda name: tmp_path / name) if memmap else (lambda name: None)
    rb = DemoSeededReplay(30, 20, terminal_share=0.5, stop_share=0.5, memmap_dir=mm("a"))
    rb.extend(_transitions(25, 5, 0.0))
    rb.extend_demos(_transitions(12, 4, 1.0, stop_every=6))
    rb.save(tmp_path / "saved")
    again = DemoSeededReplay(30, 20, terminal_share=0.5, stop_share=0.5, memmap_dir=mm("b"))
    again.load(tmp_path / "saved")
    assert again.sizes() == rb.sizes() == {"env": 25, "demo": 12}
    for name in ("env", "demo"):
        a, b = getattr(rb, name), getattr(again, name)
        assert (a.storage[: len(a)] == b.storage[: len(b)]).all(), name
        assert torch.equal(a.sampler.members(a.storage), b.sampler.members(b.storage)), name
    assert torch.equal(again.demo_stops.sampler.members(again.demo.storage), torch.tensor([5, 11]))
    torch.manual_seed(1)
    x = rb.sample(16)
    torch.manual_seed(1)
    y = again.sample(16)
    assert torch.equal(x["row"], y["row"]) and torch.equal(x["x"], y["x"])  # the same batches as before the save
    demos = DemoSeededReplay(1, 20)  # only the demonstrations, e.g. to seed another run
    demos.load(tmp_path / "saved", parts=("demo",))
    assert demos.sizes() == {"env": 0, "demo": 12}


def _flip_a_byte(saved: Path) -> None:
    path = saved / "env" / "storage" / "x.memmap"
    data = bytearray(path.read_bytes())
    data[5] ^= 0xFF  # in the first row: the file is the buffer's capacity long, and only stored rows count
    path.write_bytes(bytes(data))


def _truncate_a_memmap(saved: Path) -> None:
    path = saved / "env" / "storage" / "row.memmap"
    path.write_bytes(path.read_bytes()[:8])  # one row of 25 left


def _remove_a_memmap(saved: Path) -> None:
    (saved / "demo" / "storage" / "action.memmap").unlink()


def _edit_sizes(saved: Path, what: str) -> None:
    """sizes.txt with the env buffer's `what` ("count" or "checksum") changed."""
    sizes = saved / "sizes.txt"
    lines = []
    for line in sizes.read_text().splitlines():
        name, n, cap, checksum = line.split()
        if name == "env":
            n, checksum = {"count": (str(int(n) - 1), checksum), "checksum": (n, str(int(checksum) + 1))}[what]
        lines.append(" ".join((name, n, cap, checksum)))
    sizes.write_text("\n".join(lines) + "\n")


def _edit_the_checksum(saved: Path) -> None:
    _edit_sizes(saved, "checksum")


def _edit_the_count(saved: Path) -> None:
    _edit_sizes(saved, "count")


DAMAGES = [
    (_flip_a_byte, r"env buffer's content differs from what was saved \(checksum\)"),
    (_truncate_a_memmap, r"env buffer's content differs from what was saved \(checksum\)"),
    (_remove_a_memmap, r"demo buffer('s content differs .*checksum| cannot be read back)"),
    (_edit_the_checksum, r"env buffer's content differs from what was saved \(checksum\)"),
    (_edit_the_count, r"env buffer read back 25 transitions, the file says 24"),
]


@pytest.mark.parametrize(("damage", "message"), DAMAGES, ids=[d.__name__.strip("_") for d, _ in DAMAGES])
def test_a_damaged_saved_replay_is_refused(tmp_path, damage, message):
    rb = DemoSeededReplay(30, 20)
    rb.extend(_transitions(25, 5, 0.0))
    rb.extend_demos(_transitions(12, 4, 1.0, stop_every=6))
    rb.save(tmp_path / "saved")
    DemoSeededReplay(30, 20).load(tmp_path / "saved")  # intact: read back
    damage(tmp_path / "saved")
    with pytest.raises(ValueError, match=message):
        DemoSeededReplay(30, 20).load(tmp_path / "saved")
