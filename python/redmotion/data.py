"""A torch-agnostic iterable dataset over scenario shards.

``ScenarioDataset`` can be wrapped by ``torch.utils.data.DataLoader`` (it subclasses
``torch.utils.data.IterableDataset`` when torch is installed, and works without it). With
several loader workers, and across distributed ranks, each worker reads a disjoint set of
files: worker ``w`` of ``W`` on rank ``r`` of ``R`` takes every ``W * R``-th file starting at
``r * W + w``. The reading itself (and its threads) is the Rust reader's.
"""

from typing import Any, Callable, Iterator, Optional, Sequence, Union
import os

from . import _redmotion

try:  # The DataLoader only needs __iter__; subclassing keeps torch's type checks happy.
    from torch.utils.data import IterableDataset as _Base  # type: ignore
except ImportError:  # pragma: no cover - torch is optional
    _Base = object  # type: ignore

PathArg = Union[str, "os.PathLike[str]", Sequence[Union[str, "os.PathLike[str]"]]]


def _worker_part() -> "tuple[int, int]":
    """(index, count) of this process's part: loader worker x distributed rank."""
    index, count = 0, 1
    try:
        import torch.utils.data as tud  # type: ignore

        info = tud.get_worker_info()
        if info is not None:
            index, count = info.id, info.num_workers
        import torch.distributed as dist  # type: ignore

        if dist.is_available() and dist.is_initialized():
            rank, world = dist.get_rank(), dist.get_world_size()
            index, count = rank * count + index, world * count
    except ImportError:
        pass
    return index, count


class ScenarioDataset(_Base):  # type: ignore[misc]
    """Iterable over the scenarios of WOMD shards (``format="womd"``), WOMD v1.0 tf.Example
    shards (``"tf_example"``) or AV2 scenario folders (``"av2"``), each passed through
    ``transform`` (e.g. ``redmotion.features.variant_b``, then your own tensor conversion).
    ``shard_index``/``num_shards`` split the input further (one part per node), as the CLI's
    ``--shard I/N`` splits it."""

    def __init__(
        self,
        paths: PathArg,
        transform: Optional[Callable[[Any], Any]] = None,
        format: str = "womd",
        skip_corrupt: bool = False,
        shard_index: int = 0,
        num_shards: int = 1,
        threads: Optional[int] = None,
    ) -> None:
        if format not in ("womd", "tf_example", "av2"):
            raise ValueError(f"format {format!r}: expected 'womd', 'tf_example' or 'av2'")
        self.paths = paths
        self.transform = transform
        self.format = format
        self.skip_corrupt = skip_corrupt
        self.shard_index = shard_index
        self.num_shards = num_shards
        self.threads = threads

    def __iter__(self) -> Iterator[Any]:
        index, count = _worker_part()
        part, parts = self.shard_index * count + index, self.num_shards * count
        if self.format == "womd":
            items = _redmotion.read_womd(
                self.paths, self.skip_corrupt, part, parts, self.threads
            )
        elif self.format == "tf_example":
            items = (
                e.to_scenario()
                for e in _redmotion.read_examples(
                    self.paths, self.skip_corrupt, part, parts, self.threads
                )
            )
        else:
            items = _redmotion.read_av2(self.paths, part, parts, self.threads)
        for s in items:
            yield s if self.transform is None else self.transform(s)


__all__ = ["ScenarioDataset"]
